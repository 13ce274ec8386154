<?xml version="1.0" encoding="UTF-8"?>
<!-- US-101-like section (southbound Hollywood Freeway near Lankershim): x is the direction of
     travel in metres, the observed section is 0 <= x <= 640 (NGSIM Local_Y 0..2100 ft).
     Node y = 0 is the median-side road edge: lanes spread to the right (negative y). -->
<nodes>
    <node id="start"    x="-1400" y="0"/>
    <node id="merge"    x="40"    y="0"/>
    <node id="diverge"  x="520"   y="0"/>
    <node id="drop"     x="1150"  y="0"/>
    <node id="end"      x="1700"  y="0"/>
    <node id="ramp_on"  x="-320"  y="-60"/>
    <node id="ramp_off" x="820"   y="-60"/>
</nodes>
