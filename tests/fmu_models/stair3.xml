<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Stair3"
    instantiationToken="{51a13000-0000-4000-8000-000000000004}">
  <ModelExchange modelIdentifier="Stair3"/>
  <CoSimulation modelIdentifier="Stair3" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions><Unit name="s"><BaseUnit s="1"/></Unit></UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="10" stepSize="0.2"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Int32 name="counter" valueReference="1" description="counts the periods" causality="output"
        variability="discrete" initial="exact" start="1"/>
    <Float64 name="period" valueReference="2" causality="parameter" variability="fixed" unit="s"
        start="1" min="1e-6"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1"/>
  </ModelStructure>
</fmiModelDescription>
