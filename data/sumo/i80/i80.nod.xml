<?xml version="1.0" encoding="UTF-8"?>
<!-- I-80-like section (eastbound, Emeryville): six lanes, the observed section is
     0 <= x <= 500 (NGSIM Local_Y 0..1650 ft). The Powell Street on-ramp joins at the start
     through a 200 m acceleration lane (NGSIM lane 7). -->
<nodes>
    <node id="start"    x="-1400" y="0"/>
    <node id="merge"    x="20"    y="0"/>
    <node id="accel_end" x="220"  y="0"/>
    <node id="drop"     x="1000"  y="0"/>
    <node id="end"      x="1600"  y="0"/>
    <node id="ramp_on"  x="-300"  y="-60"/>
</nodes>
