  <UnitDefinitions>
    <Unit name="m">
      <BaseUnit kg="0" m="1" s="0" A="0" K="0" mol="0" cd="0" rad="0" factor="1" offset="0"/>
      <DisplayUnit name="mm" factor="1000" offset="0" inverse="false"/>
      <Annotations><Annotation type="org.example.unit"><note text="a tool's own XML"/></Annotation></Annotations>
    </Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <Float64Type name="Length" description="a length" quantity="Length" unit="m" displayUnit="mm" relativeQuantity="false" unbounded="false" min="-1000" max="1000" nominal="1"/>
    <Float32Type name="Length32" description="a length" quantity="Length" unit="m" displayUnit="mm" relativeQuantity="false" unbounded="false" min="-1000" max="1000" nominal="1"/>
    <Int8Type name="Small" description="a small count" quantity="Count" min="-8" max="8"/>
    <UInt64Type name="Big" description="a big count" quantity="Count" min="0" max="1000000"/>
    <BooleanType name="Flag" description="a flag"/>
    <StringType name="Text" description="a text"/>
    <BinaryType name="Blob" description="bytes" mimeType="application/octet-stream" maxSize="16"/>
    <EnumerationType name="Mode" description="a mode" quantity="Mode">
      <Item name="off" value="1" description="switched off"/>
      <Item name="on" value="2" description="switched on"/>
    </EnumerationType>
    <ClockType name="Tick" description="a clock" canBeDeactivated="false" priority="1" intervalVariability="constant" intervalDecimal="0.1" shiftDecimal="0" supportsFraction="false" resolution="10" intervalCounter="1" shiftCounter="0"/>
  </TypeDefinitions>
  <LogCategories>
    <Category name="logEvents" description="events"/>
  </LogCategories>
