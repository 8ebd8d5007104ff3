<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Switch3"
    instantiationToken="{5a17c300-0000-4000-8000-000000000005}">
  <ModelExchange modelIdentifier="Switch3"/>
  <UnitDefinitions><Unit name="s"><BaseUnit s="1"/></Unit></UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="1"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="x" valueReference="1" description="integrates 1 until t_switch"
        causality="output" variability="continuous" initial="exact" start="0" unit="s"/>
    <Float64 name="der(x)" valueReference="2" causality="local" variability="continuous"
        derivative="1"/>
    <Float64 name="t_switch" valueReference="3" description="time of the time event"
        causality="parameter" variability="fixed" unit="s" start="0.25"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1" dependencies="1"/>
    <ContinuousStateDerivative valueReference="2"/>
    <InitialUnknown valueReference="2"/>
  </ModelStructure>
</fmiModelDescription>
