<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="di2" guid="{5b1c3a7e-di2-0001}"
  description="Double integrator (test FMU of rt-runner)" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="di2"/>
  <CoSimulation modelIdentifier="di2" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0" stepSize="0.01"/>
  <ModelVariables>
    <ScalarVariable name="pos" valueReference="0" causality="local" variability="continuous" initial="exact">
      <Real start="1"/>
    </ScalarVariable>
    <ScalarVariable name="vel" valueReference="1" causality="local" variability="continuous" initial="exact">
      <Real start="0"/>
    </ScalarVariable>
    <ScalarVariable name="der(pos)" valueReference="2" causality="local" variability="continuous">
      <Real derivative="1"/>
    </ScalarVariable>
    <ScalarVariable name="der(vel)" valueReference="3" causality="local" variability="continuous">
      <Real derivative="2"/>
    </ScalarVariable>
    <ScalarVariable name="force" valueReference="4" causality="input" variability="continuous">
      <Real start="0"/>
    </ScalarVariable>
    <ScalarVariable name="pos_meas" valueReference="5" causality="output" variability="continuous">
      <Real/>
    </ScalarVariable>
    <ScalarVariable name="vel_meas" valueReference="6" causality="output" variability="continuous">
      <Real/>
    </ScalarVariable>
    <ScalarVariable name="mass" valueReference="7" causality="parameter" variability="tunable">
      <Real start="1"/>
    </ScalarVariable>
    <ScalarVariable name="fail_at" valueReference="8" causality="parameter" variability="fixed">
      <Real start="-1"/>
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
