<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="bounce2" guid="{bounce2-0001}"
  description="Bouncing ball: a state event (test FMU of rt-runner)" numberOfEventIndicators="1">
  <ModelExchange modelIdentifier="bounce2"/>
  <DefaultExperiment startTime="0" stepSize="0.01"/>
  <ModelVariables>
    <ScalarVariable name="h" valueReference="0" causality="local" variability="continuous" initial="exact">
      <Real start="1"/>
    </ScalarVariable>
    <ScalarVariable name="v" valueReference="1" causality="local" variability="continuous" initial="exact">
      <Real start="0"/>
    </ScalarVariable>
    <ScalarVariable name="der(h)" valueReference="2" causality="local" variability="continuous">
      <Real derivative="1"/>
    </ScalarVariable>
    <ScalarVariable name="der(v)" valueReference="3" causality="local" variability="continuous">
      <Real derivative="2"/>
    </ScalarVariable>
    <ScalarVariable name="force" valueReference="4" causality="input" variability="continuous">
      <Real start="0"/>
    </ScalarVariable>
    <ScalarVariable name="h_out" valueReference="5" causality="output" variability="continuous">
      <Real/>
    </ScalarVariable>
    <ScalarVariable name="v_out" valueReference="6" causality="output" variability="continuous">
      <Real/>
    </ScalarVariable>
    <ScalarVariable name="e" valueReference="7" causality="parameter" variability="tunable">
      <Real start="0.8"/>
    </ScalarVariable>
    <ScalarVariable name="g" valueReference="8" causality="parameter" variability="fixed">
      <Real start="9.81"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="6"/>
      <Unknown index="7"/>
    </Outputs>
    <Derivatives>
      <Unknown index="3"/>
      <Unknown index="4"/>
    </Derivatives>
  </ModelStructure>
</fmiModelDescription>
