<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Ball2" guid="{b5a1c7e0-0000-4000-8000-000000000002}"
    variableNamingConvention="structured" numberOfEventIndicators="1">
  <ModelExchange modelIdentifier="Ball2"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="2" tolerance="1e-8"/>
  <ModelVariables>
    <ScalarVariable name="h" valueReference="0" causality="output" variability="continuous" initial="exact">
      <Real start="1" unit="m"/></ScalarVariable>
    <ScalarVariable name="der(h)" valueReference="1" causality="local" variability="continuous">
      <Real derivative="1" unit="m/s"/></ScalarVariable>
    <ScalarVariable name="v" valueReference="2" causality="output" variability="continuous" initial="exact">
      <Real start="0" unit="m/s" reinit="true"/></ScalarVariable>
    <ScalarVariable name="der(v)" valueReference="3" causality="local" variability="continuous">
      <Real derivative="3" unit="m/s2"/></ScalarVariable>
    <ScalarVariable name="g" valueReference="4" causality="parameter" variability="fixed" initial="exact">
      <Real start="9.81" unit="m/s2" min="0"/></ScalarVariable>
    <ScalarVariable name="e" valueReference="5" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.7" min="0" max="1"/></ScalarVariable>
    <ScalarVariable name="period" valueReference="6" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.25" unit="s" min="1e-6"/></ScalarVariable>
    <ScalarVariable name="step_time" valueReference="7" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.5" unit="s"/></ScalarVariable>
    <ScalarVariable name="fail_time" valueReference="16" causality="parameter" variability="fixed" initial="exact">
      <Real start="1e300" unit="s"/></ScalarVariable>
    <ScalarVariable name="bounces" valueReference="8" causality="output" variability="discrete" initial="exact">
      <Integer start="0"/></ScalarVariable>
    <ScalarVariable name="ticks" valueReference="9" causality="output" variability="discrete" initial="exact">
      <Integer start="0"/></ScalarVariable>
    <ScalarVariable name="n_in" valueReference="10" causality="input" variability="discrete">
      <Integer start="0"/></ScalarVariable>
    <ScalarVariable name="n_out" valueReference="11" causality="output" variability="discrete" initial="calculated">
      <Integer/></ScalarVariable>
    <ScalarVariable name="step_events" valueReference="12" causality="output" variability="discrete" initial="exact">
      <Integer start="0"/></ScalarVariable>
    <ScalarVariable name="lit" valueReference="13" causality="output" variability="discrete" initial="exact">
      <Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="b_in" valueReference="14" causality="input" variability="discrete">
      <Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="label" valueReference="15" causality="output" variability="constant" initial="exact">
      <String start="ball"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="1" dependencies="1"/>
      <Unknown index="3" dependencies="3"/>
      <Unknown index="10" dependencies=""/>
      <Unknown index="11" dependencies=""/>
      <Unknown index="13" dependencies="12 16"/>
      <Unknown index="14" dependencies=""/>
      <Unknown index="15" dependencies=""/>
      <Unknown index="17" dependencies=""/>
    </Outputs>
    <Derivatives>
      <Unknown index="2" dependencies="3"/>
      <Unknown index="4" dependencies=""/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="2"/>
      <Unknown index="4"/>
      <Unknown index="13"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
