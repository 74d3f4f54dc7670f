    <Float32 name="all_Float32" valueReference="100" description="every optional attribute" canHandleMultipleSetPerTimeInstant="true" intermediateUpdate="false" clocks="120" causality="local" variability="continuous" previous="100" declaredType="Length32" initial="exact" quantity="Length" unit="m" displayUnit="mm" relativeQuantity="false" unbounded="false" min="-10" max="10" nominal="1e-4" start="0.5 0.25" derivative="2" reinit="false">
      <Annotations><Annotation type="org.example.var"><hint level="1"/></Annotation></Annotations>
      <Dimension start="2"/>
      <Alias name="all_Float32_alias" description="another name" displayUnit="mm"/>
    </Float32>
    <Float64 name="all_Float64" valueReference="101" description="every optional attribute" canHandleMultipleSetPerTimeInstant="true" intermediateUpdate="false" clocks="120" causality="local" variability="continuous" previous="101" declaredType="Length" initial="exact" quantity="Length" unit="m" displayUnit="mm" relativeQuantity="false" unbounded="false" min="-10" max="10" nominal="1e-4" start="0.5 0.25" derivative="2" reinit="false">
      <Annotations><Annotation type="org.example.var"><hint level="1"/></Annotation></Annotations>
      <Dimension start="2"/>
      <Alias name="all_Float64_alias" description="another name" displayUnit="mm"/>
    </Float64>
    <Int8 name="all_Int8" valueReference="102" description="every optional attribute" canHandleMultipleSetPerTimeInstant="true" intermediateUpdate="false" clocks="120" causality="parameter" variability="fixed" declaredType="Small" initial="exact" quantity="Count" min="0" max="8" start="1 2">
      <Annotations><Annotation type="org.example.var"><hint level="1"/></Annotation></Annotations>
      <Dimension start="2"/>
      <Alias name="all_Int8_alias" description="another name"/>
    </Int8>
    <UInt8 name="all_UInt8" valueReference="103" description="every optional attribute" canHandleMultipleSetPerTimeInstant="true" intermediateUpdate="false" clocks="120" causality="parameter" variability="fixed" initial="exact" quantity="Count" min="0" max="8" start="1 2">
      <Annotations><Annotation type="org.example.var"><hint level="1"/></Annotation></Annotations>
      <Dimension start="2"/>
      <Alias name="all_UInt8_alias" description="another name"/>
    </UInt8>
    <Int16 name="all_Int16" valueReference="104" description="every optional attribute" canHandleMultipleSetPerTimeInstant="true" intermediateUpdate="false" clocks="120" causality="parameter" variability="fixed" initial="exact" quantity="Count" min="0" max="8" start="1 2">
      <Annotations><Annotation type="org.example.var"><hint level="1"/></Annotation></Annotations>
      <Dimension start="2"/>
      <Alias name="all_Int16_alias" description="another name"/>
    </Int16>
    <UInt16 name="all_UInt16" valueReference="105" description="every optional attribute" canHandleMultipleSetPerTimeInstant="true" intermediateUpdate="false" clocks="120" causality="parameter" variability="fixed" initial="exact" quantity="Count" min="0" max="8" start="1 2">
      <Annotations><Annotation type="org.example.var"><hint level="1"/></Annotation></Annotations>
      <Dimension start="2"/>
      <Alias name="all_UInt16_alias" description="another name"/>
    </UInt16>
    <Int32 name="all_Int32" valueReference="106" description="every optional attribute" canHandleMultipleSetPerTimeInstant="true" intermediateUpdate="false" clocks="120" causality="parameter" variability="fixed" initial="exact" quantity="Count" min="0" max="8" start="1 2">
      <Annotations><Annotation type="org.example.var"><hint level="1"/></Annotation></Annotations>
      <Dimension start="2"/>
      <Alias name="all_Int32_alias" description="another name"/>
    </Int32>
    <UInt32 name="all_UInt32" valueReference="107" description="every optional attribute" canHandleMultipleSetPerTimeInstant="true" intermediateUpdate="false" clocks="120" causality="parameter" variability="fixed" initial="exact" quantity="Count" min="0" max="8" start="1 2">
      <Annotations><Annotation type="org.example.var"><hint level="1"/></Annotation></Annotations>
      <Dimension start="2"/>
      <Alias name="all_UInt32_alias" description="another name"/>
    </UInt32>
    <Int64 name="all_Int64" valueReference="108" description="every optional attribute" canHandleMultipleSetPerTimeInstant="true" intermediateUpdate="false" clocks="120" causality="parameter" variability="fixed" initial="exact" quantity="Count" min="0" max="8" start="1 2">
      <Annotations><Annotation type="org.example.var"><hint level="1"/></Annotation></Annotations>
      <Dimension start="2"/>
      <Alias name="all_Int64_alias" description="another name"/>
    </Int64>
    <UInt64 name="all_UInt64" valueReference="109" description="every optional attribute" canHandleMultipleSetPerTimeInstant="true" intermediateUpdate="false" clocks="120" causality="parameter" variability="fixed" declaredType="Big" initial="exact" quantity="Count" min="0" max="8" start="1 2">
      <Annotations><Annotation type="org.example.var"><hint level="1"/></Annotation></Annotations>
      <Dimension start="2"/>
      <Alias name="all_UInt64_alias" description="another name"/>
    </UInt64>
    <Boolean name="all_Boolean" valueReference="110" description="every optional attribute" canHandleMultipleSetPerTimeInstant="true" intermediateUpdate="false" clocks="120" causality="parameter" variability="fixed" declaredType="Flag" initial="exact" start="true false">
      <Annotations><Annotation type="org.example.var"><hint level="1"/></Annotation></Annotations>
      <Dimension start="2"/>
      <Alias name="all_Boolean_alias" description="another name"/>
    </Boolean>
    <String name="all_String" valueReference="111" description="every optional attribute" canHandleMultipleSetPerTimeInstant="true" intermediateUpdate="false" clocks="120" causality="parameter" variability="fixed" declaredType="Text" initial="exact">
      <Annotations><Annotation type="org.example.var"><hint level="1"/></Annotation></Annotations>
      <Dimension start="2"/>
      <Start value="one"/>
      <Start value="two"/>
      <Alias name="all_String_alias" description="another name"/>
    </String>
    <Binary name="all_Binary" valueReference="112" description="every optional attribute" canHandleMultipleSetPerTimeInstant="true" intermediateUpdate="false" clocks="120" causality="parameter" variability="fixed" declaredType="Blob" initial="exact" mimeType="application/octet-stream" maxSize="4">
      <Annotations><Annotation type="org.example.var"><hint level="1"/></Annotation></Annotations>
      <Dimension start="2"/>
      <Start value="0a0b"/>
      <Start value="ff"/>
      <Alias name="all_Binary_alias" description="another name"/>
    </Binary>
    <Enumeration name="all_Enumeration" valueReference="113" description="every optional attribute" canHandleMultipleSetPerTimeInstant="true" intermediateUpdate="false" clocks="120" causality="parameter" variability="fixed" declaredType="Mode" initial="exact" quantity="Mode" min="1" max="2" start="1 2">
      <Annotations><Annotation type="org.example.var"><hint level="1"/></Annotation></Annotations>
      <Dimension start="2"/>
      <Alias name="all_Enumeration_alias" description="another name"/>
    </Enumeration>
    <Clock name="all_Clock" valueReference="120" description="every optional attribute" causality="input" variability="discrete" canHandleMultipleSetPerTimeInstant="false" intermediateUpdate="false" previous="120" clocks="120" declaredType="Tick" canBeDeactivated="false" priority="1" intervalVariability="constant" intervalDecimal="0.1" shiftDecimal="0" supportsFraction="false" resolution="10" intervalCounter="1" shiftCounter="0">
      <Annotations><Annotation type="org.example.var"><hint level="1"/></Annotation></Annotations>
      <Alias name="all_Clock_alias" description="another name"/>
    </Clock>
