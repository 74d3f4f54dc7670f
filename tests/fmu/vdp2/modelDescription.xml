<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="vanderpol" guid="{6c2d4b8f-vdp2-0001}"
  description="Van der Pol oscillator with a forcing input (test FMU of rt-runner)" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="vdp2"/>
  <CoSimulation modelIdentifier="vdp2" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0" stepSize="0.05"/>
  <ModelVariables>
    <ScalarVariable name="x1" valueReference="0" causality="local" variability="continuous" initial="exact">
      <Real start="2"/>
    </ScalarVariable>
    <ScalarVariable name="x2" valueReference="1" causality="local" variability="continuous" initial="exact">
      <Real start="0"/>
    </ScalarVariable>
    <ScalarVariable name="der(x1)" valueReference="2" causality="local" variability="continuous">
      <Real derivative="1"/>
    </ScalarVariable>
    <ScalarVariable name="der(x2)" valueReference="3" causality="local" variability="continuous">
      <Real derivative="2"/>
    </ScalarVariable>
    <ScalarVariable name="u" valueReference="4" causality="input" variability="continuous">
      <Real start="0"/>
    </ScalarVariable>
    <ScalarVariable name="x1_meas" valueReference="5" causality="output" variability="continuous">
      <Real/>
    </ScalarVariable>
    <ScalarVariable name="mu" valueReference="6" causality="parameter" variability="tunable">
      <Real start="1"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="6"/>
    </Outputs>
    <Derivatives>
      <Unknown index="3"/>
      <Unknown index="4"/>
    </Derivatives>
  </ModelStructure>
</fmiModelDescription>
