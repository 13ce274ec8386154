<?xml version="1.0" encoding="UTF-8"?>
<!-- 12 ft (3.66 m) lanes like the real road. Lane index 0 is the kerb side; NGSIM numbers lanes
     from the median (Lane_ID 1), so the converter maps index i of an n-lane edge to n - i.
     The auxiliary lane between the on-ramp (Ventura) and the off-ramp (Cahuenga) is lane 6.
     630 m downstream of the section a 12 m/s stretch (a curve, a grade) is the bottleneck whose
     queue reaches back into the observed section once demand grows, as the real one does in the
     morning peak. (A lane drop there jammed the road solid, with vehicles stuck for minutes.) -->
<!-- Ramps are drawn by their centre line so that they meet the auxiliary lane (centre y = -20.13). -->
<edges>
    <edge id="upstream"  from="start"   to="merge"    numLanes="5" speed="29.0" width="3.66" priority="3"/>
    <edge id="onramp"    from="ramp_on" to="merge"    numLanes="1" speed="20.0" width="3.66" priority="2"
          spreadType="center" shape="-320,-60 -150,-30 40,-20.13"/>
    <edge id="weave"     from="merge"   to="diverge"  numLanes="6" speed="29.0" width="3.66" priority="3"/>
    <edge id="offramp"   from="diverge" to="ramp_off" numLanes="1" speed="20.0" width="3.66" priority="2"
          spreadType="center" shape="520,-20.13 680,-30 820,-60"/>
    <edge id="mainline"  from="diverge" to="drop"     numLanes="5" speed="29.0" width="3.66" priority="3"/>
    <edge id="bottleneck" from="drop"   to="end"      numLanes="5" speed="12.0" width="3.66" priority="3"/>
</edges>
