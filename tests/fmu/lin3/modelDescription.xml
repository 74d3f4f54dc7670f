<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="lin3" instantiationToken="{lin3-0001}"
  description="Linear system with a structural parameter and arrays (test FMU of rt-runner)">
  <ModelExchange modelIdentifier="lin3"/>
  <CoSimulation modelIdentifier="lin3"/>
  <DefaultExperiment startTime="0" stepSize="0.01"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <UInt64 name="n" valueReference="1" causality="structuralParameter" variability="fixed" start="2"/>
    <Float64 name="x" valueReference="2" causality="local" variability="continuous" initial="exact" start="1 0">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="der(x)" valueReference="3" causality="local" variability="continuous" derivative="2">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="u" valueReference="4" causality="input" variability="continuous" start="0"/>
    <Float64 name="y" valueReference="5" causality="output" variability="continuous">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="A" valueReference="6" causality="parameter" variability="tunable" start="0 1 0 0">
      <Dimension valueReference="1"/>
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="b" valueReference="7" causality="parameter" variability="tunable" start="0 1">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="gain" valueReference="8" causality="parameter" variability="tunable" start="1"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="5"/>
    <ContinuousStateDerivative valueReference="3"/>
  </ModelStructure>
</fmiModelDescription>
