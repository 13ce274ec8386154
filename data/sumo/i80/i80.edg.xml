<?xml version="1.0" encoding="UTF-8"?>
<!-- 12 ft lanes. The acceleration lane is index 0 of the 7-lane edge (NGSIM Lane_ID 7).
     A lane drop 500 m downstream of the section is the bottleneck. -->
<edges>
    <edge id="upstream"   from="start"     to="merge"     numLanes="6" speed="29.0" width="3.66" priority="3"/>
    <edge id="onramp"     from="ramp_on"   to="merge"     numLanes="1" speed="18.0" width="3.66" priority="2"
          spreadType="center" shape="-300,-60 -140,-32 20,-23.79"/>
    <edge id="accel"      from="merge"     to="accel_end" numLanes="7" speed="29.0" width="3.66" priority="3"/>
    <edge id="mainline"   from="accel_end" to="drop"      numLanes="6" speed="29.0" width="3.66" priority="3"/>
    <edge id="bottleneck" from="drop"      to="end"       numLanes="5" speed="25.0" width="3.66" priority="3"/>
</edges>
