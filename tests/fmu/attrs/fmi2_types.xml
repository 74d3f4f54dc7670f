  <UnitDefinitions>
    <Unit name="m">
      <BaseUnit kg="0" m="1" s="0" A="0" K="0" mol="0" cd="0" rad="0" factor="1" offset="0"/>
      <DisplayUnit name="mm" factor="1000" offset="0"/>
    </Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <SimpleType name="Length" description="a length">
      <Real quantity="Length" unit="m" displayUnit="mm" relativeQuantity="false" min="-1000" max="1000" nominal="1" unbounded="false"/>
    </SimpleType>
    <SimpleType name="Count" description="a count">
      <Integer quantity="Count" min="0" max="100"/>
    </SimpleType>
    <SimpleType name="Flag" description="a flag">
      <Boolean/>
    </SimpleType>
    <SimpleType name="Text" description="a text">
      <String/>
    </SimpleType>
    <SimpleType name="Mode" description="a mode">
      <Enumeration quantity="Mode">
        <Item name="off" value="1" description="switched off"/>
        <Item name="on" value="2" description="switched on"/>
      </Enumeration>
    </SimpleType>
  </TypeDefinitions>
  <LogCategories>
    <Category name="logEvents" description="events"/>
  </LogCategories>
