<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Tank3"
    instantiationToken="{7a9c1d20-0000-4000-8000-000000000003}" variableNamingConvention="structured">
  <ModelExchange modelIdentifier="Tank3"/>
  <CoSimulation modelIdentifier="Tank3" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="1"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="x" valueReference="1" causality="output" variability="continuous" initial="exact" unit="m" start="0 0 0">
      <Dimension start="3"/></Float64>
    <Float64 name="der(x)" valueReference="2" causality="local" variability="continuous" derivative="1" unit="m/s">
      <Dimension start="3"/></Float64>
    <Float64 name="u" valueReference="3" causality="input" variability="continuous" unit="m" start="0 0 0">
      <Dimension start="3"/></Float64>
    <Float64 name="k" valueReference="4" causality="parameter" variability="fixed" start="1"/>
    <Float64 name="tau" valueReference="5" causality="parameter" variability="fixed" unit="s" start="0.1" min="1e-6"/>
    <Float64 name="period" valueReference="6" causality="parameter" variability="fixed" unit="s" start="0.25" min="1e-6"/>
    <Int32 name="ticks" valueReference="7" causality="output" variability="discrete" initial="exact" start="0"/>
    <Boolean name="flag" valueReference="8" causality="output" variability="discrete" initial="exact" start="false"/>
    <Int32 name="n_in" valueReference="9" causality="input" variability="discrete" start="0"/>
    <Int64 name="n_out" valueReference="10" causality="output" variability="discrete" initial="calculated"/>
    <Float32 name="y32" valueReference="11" causality="output" variability="continuous" initial="calculated" unit="m"/>
    <Float64 name="z" valueReference="12" causality="local" variability="continuous" initial="calculated"/>
    <Float64 name="threshold" valueReference="13" causality="parameter" variability="fixed" unit="m" start="0.5"/>
    <Int32 name="crossings" valueReference="14" causality="output" variability="discrete" initial="exact" start="0"/>
    <String name="label" valueReference="15" causality="output" variability="constant" initial="exact">
      <Start value="tank"/></String>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1" dependencies="1"/>
    <Output valueReference="7" dependencies=""/>
    <Output valueReference="8" dependencies=""/>
    <Output valueReference="10" dependencies="9"/>
    <Output valueReference="11" dependencies="1"/>
    <Output valueReference="14" dependencies=""/>
    <Output valueReference="15" dependencies=""/>
    <ContinuousStateDerivative valueReference="2"/>
    <InitialUnknown valueReference="2"/>
    <InitialUnknown valueReference="10"/>
    <InitialUnknown valueReference="11"/>
    <EventIndicator valueReference="12"/>
  </ModelStructure>
</fmiModelDescription>
