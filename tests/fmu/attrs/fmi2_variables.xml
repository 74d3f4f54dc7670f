    <ScalarVariable name="all_Real" valueReference="100" description="every optional attribute" causality="local" variability="continuous" initial="exact" canHandleMultipleSetPerTimeInstant="true">
      <Real declaredType="Length" quantity="Length" unit="m" displayUnit="mm" relativeQuantity="false" min="-10" max="10" nominal="1e-4" unbounded="false" start="0.5" derivative="1" reinit="false"/>
      <Annotations><Tool name="org.example"><hint level="1"/></Tool></Annotations>
    </ScalarVariable>
    <ScalarVariable name="all_Integer" valueReference="101" description="every optional attribute" causality="parameter" variability="fixed" initial="exact" canHandleMultipleSetPerTimeInstant="true">
      <Integer declaredType="Count" quantity="Count" min="0" max="8" start="1"/>
      <Annotations><Tool name="org.example"><hint level="1"/></Tool></Annotations>
    </ScalarVariable>
    <ScalarVariable name="all_Boolean" valueReference="102" description="every optional attribute" causality="parameter" variability="fixed" initial="exact" canHandleMultipleSetPerTimeInstant="true">
      <Boolean declaredType="Flag" start="true"/>
      <Annotations><Tool name="org.example"><hint level="1"/></Tool></Annotations>
    </ScalarVariable>
    <ScalarVariable name="all_String" valueReference="103" description="every optional attribute" causality="parameter" variability="fixed" initial="exact" canHandleMultipleSetPerTimeInstant="true">
      <String declaredType="Text" start="one"/>
      <Annotations><Tool name="org.example"><hint level="1"/></Tool></Annotations>
    </ScalarVariable>
    <ScalarVariable name="all_Enumeration" valueReference="104" description="every optional attribute" causality="parameter" variability="fixed" initial="exact" canHandleMultipleSetPerTimeInstant="true">
      <Enumeration declaredType="Mode" quantity="Mode" min="1" max="2" start="2"/>
      <Annotations><Tool name="org.example"><hint level="1"/></Tool></Annotations>
    </ScalarVariable>
