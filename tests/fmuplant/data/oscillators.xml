<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="oscillators" guid="{5b1a1d5e-0000-4000-8000-0000000000a1}"
  description="two spring-coupled damped pendulums (resilient-dsc tests)" generationTool="hand-written"
  variableNamingConvention="flat" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="oscillators">
    <SourceFiles><File name="oscillators.c"/></SourceFiles>
  </ModelExchange>
  <CoSimulation modelIdentifier="oscillators" canHandleVariableCommunicationStepSize="true">
    <SourceFiles><File name="oscillators.c"/></SourceFiles>
  </CoSimulation>
  <DefaultExperiment startTime="0" stopTime="5" tolerance="1e-8"/>
  <ModelVariables>
    <ScalarVariable name="p1" valueReference="0" causality="local" variability="continuous" initial="exact"><Real start="0.6"/></ScalarVariable>
    <ScalarVariable name="v1" valueReference="1" causality="local" variability="continuous" initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="p2" valueReference="2" causality="local" variability="continuous" initial="exact"><Real start="-0.3"/></ScalarVariable>
    <ScalarVariable name="v2" valueReference="3" causality="local" variability="continuous" initial="exact"><Real start="0.2"/></ScalarVariable>
    <ScalarVariable name="der(p1)" valueReference="4" causality="local" variability="continuous"><Real derivative="1"/></ScalarVariable>
    <ScalarVariable name="der(v1)" valueReference="5" causality="local" variability="continuous"><Real derivative="2"/></ScalarVariable>
    <ScalarVariable name="der(p2)" valueReference="6" causality="local" variability="continuous"><Real derivative="3"/></ScalarVariable>
    <ScalarVariable name="der(v2)" valueReference="7" causality="local" variability="continuous"><Real derivative="4"/></ScalarVariable>
    <ScalarVariable name="force1" valueReference="8" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="force2" valueReference="9" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="pos1" valueReference="10" causality="output" variability="continuous" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="pos2" valueReference="11" causality="output" variability="continuous" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="k" valueReference="12" causality="parameter" variability="fixed" initial="exact"><Real start="1.5"/></ScalarVariable>
    <ScalarVariable name="c" valueReference="13" causality="parameter" variability="fixed" initial="exact"><Real start="0.1"/></ScalarVariable>
    <ScalarVariable name="kc" valueReference="14" causality="parameter" variability="fixed" initial="exact"><Real start="0.8"/></ScalarVariable>
    <ScalarVariable name="fail_time" valueReference="15" causality="parameter" variability="fixed" initial="exact"><Real start="1e300"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="11" dependencies="1"/>
      <Unknown index="12" dependencies="3"/>
    </Outputs>
    <Derivatives>
      <Unknown index="5" dependencies="2"/>
      <Unknown index="6" dependencies="1 2 3 9"/>
      <Unknown index="7" dependencies="4"/>
      <Unknown index="8" dependencies="1 3 4 10"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="5"/><Unknown index="6"/><Unknown index="7"/><Unknown index="8"/>
      <Unknown index="11"/><Unknown index="12"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
