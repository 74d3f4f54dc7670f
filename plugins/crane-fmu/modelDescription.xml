<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="crane" guid="{8c4f1e2a-crane-physics-0.1.0}"
  description="Overhead crane: cart, winch and swinging payload (crane-physics of rt-runner)"
  generationTool="rt-runner crane-fmu" variableNamingConvention="flat" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="crane"/>
  <CoSimulation modelIdentifier="crane" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0" stopTime="10" stepSize="0.02"/>
  <ModelVariables>
    <ScalarVariable name="cart_pos" valueReference="0" causality="local" variability="continuous" initial="exact">
      <Real start="0"/>
    </ScalarVariable>
    <ScalarVariable name="cart_vel" valueReference="1" causality="local" variability="continuous" initial="exact">
      <Real start="0"/>
    </ScalarVariable>
    <ScalarVariable name="cable_len" valueReference="2" causality="local" variability="continuous" initial="exact">
      <Real start="0.5"/>
    </ScalarVariable>
    <ScalarVariable name="cable_rate" valueReference="3" causality="local" variability="continuous" initial="exact">
      <Real start="0"/>
    </ScalarVariable>
    <ScalarVariable name="swing" valueReference="4" causality="local" variability="continuous" initial="exact">
      <Real start="0"/>
    </ScalarVariable>
    <ScalarVariable name="swing_rate" valueReference="5" causality="local" variability="continuous" initial="exact">
      <Real start="0"/>
    </ScalarVariable>
    <ScalarVariable name="u_cart" valueReference="6" causality="input" variability="continuous">
      <Real start="0"/>
    </ScalarVariable>
    <ScalarVariable name="u_winch" valueReference="7" causality="input" variability="continuous">
      <Real start="0"/>
    </ScalarVariable>
    <ScalarVariable name="cart_pos_meas" valueReference="8" causality="output" variability="continuous" initial="calculated">
      <Real/>
    </ScalarVariable>
    <ScalarVariable name="cable_len_meas" valueReference="9" causality="output" variability="continuous" initial="calculated">
      <Real/>
    </ScalarVariable>
    <ScalarVariable name="swing_meas" valueReference="10" causality="output" variability="continuous" initial="calculated">
      <Real/>
    </ScalarVariable>
    <ScalarVariable name="cart_mass" valueReference="11" causality="parameter" variability="fixed" initial="exact">
      <Real start="2.0"/>
    </ScalarVariable>
    <ScalarVariable name="payload_mass" valueReference="12" causality="parameter" variability="fixed" initial="exact">
      <Real start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="winch_mass" valueReference="13" causality="parameter" variability="fixed" initial="exact">
      <Real start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="cart_damping" valueReference="14" causality="parameter" variability="fixed" initial="exact">
      <Real start="5.0"/>
    </ScalarVariable>
    <ScalarVariable name="winch_damping" valueReference="15" causality="parameter" variability="fixed" initial="exact">
      <Real start="10.0"/>
    </ScalarVariable>
    <ScalarVariable name="swing_damping" valueReference="16" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.005"/>
    </ScalarVariable>
    <ScalarVariable name="cart_gain" valueReference="17" causality="parameter" variability="fixed" initial="exact">
      <Real start="10.0"/>
    </ScalarVariable>
    <ScalarVariable name="winch_gain" valueReference="18" causality="parameter" variability="fixed" initial="exact">
      <Real start="20.0"/>
    </ScalarVariable>
    <ScalarVariable name="der(cart_pos)" valueReference="19" causality="local" variability="continuous" initial="calculated">
      <Real derivative="1"/>
    </ScalarVariable>
    <ScalarVariable name="der(cart_vel)" valueReference="20" causality="local" variability="continuous" initial="calculated">
      <Real derivative="2"/>
    </ScalarVariable>
    <ScalarVariable name="der(cable_len)" valueReference="21" causality="local" variability="continuous" initial="calculated">
      <Real derivative="3"/>
    </ScalarVariable>
    <ScalarVariable name="der(cable_rate)" valueReference="22" causality="local" variability="continuous" initial="calculated">
      <Real derivative="4"/>
    </ScalarVariable>
    <ScalarVariable name="der(swing)" valueReference="23" causality="local" variability="continuous" initial="calculated">
      <Real derivative="5"/>
    </ScalarVariable>
    <ScalarVariable name="der(swing_rate)" valueReference="24" causality="local" variability="continuous" initial="calculated">
      <Real derivative="6"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="9"/>
      <Unknown index="10"/>
      <Unknown index="11"/>
    </Outputs>
    <Derivatives>
      <Unknown index="20"/>
      <Unknown index="21"/>
      <Unknown index="22"/>
      <Unknown index="23"/>
      <Unknown index="24"/>
      <Unknown index="25"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="9"/>
      <Unknown index="10"/>
      <Unknown index="11"/>
      <Unknown index="20"/>
      <Unknown index="21"/>
      <Unknown index="22"/>
      <Unknown index="23"/>
      <Unknown index="24"/>
      <Unknown index="25"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
