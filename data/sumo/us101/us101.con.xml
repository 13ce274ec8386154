<?xml version="1.0" encoding="UTF-8"?>
<!-- Explicit lane connections so the weaving section is what it is on US-101: on-ramp traffic
     enters the auxiliary lane; exiting traffic leaves from it or from the lane next to it (with
     the auxiliary lane alone, vehicles that missed it stopped at the diverge and jammed the road). -->
<connections>
    <connection from="onramp"   to="weave"    fromLane="0" toLane="0"/>
    <connection from="upstream" to="weave"    fromLane="0" toLane="1"/>
    <connection from="upstream" to="weave"    fromLane="1" toLane="2"/>
    <connection from="upstream" to="weave"    fromLane="2" toLane="3"/>
    <connection from="upstream" to="weave"    fromLane="3" toLane="4"/>
    <connection from="upstream" to="weave"    fromLane="4" toLane="5"/>
    <connection from="weave"    to="offramp"  fromLane="0" toLane="0"/>
    <connection from="weave"    to="offramp"  fromLane="1" toLane="0"/>
    <connection from="weave"    to="mainline" fromLane="1" toLane="0"/>
    <connection from="weave"    to="mainline" fromLane="2" toLane="1"/>
    <connection from="weave"    to="mainline" fromLane="3" toLane="2"/>
    <connection from="weave"    to="mainline" fromLane="4" toLane="3"/>
    <connection from="weave"    to="mainline" fromLane="5" toLane="4"/>
    <connection from="mainline" to="bottleneck" fromLane="0" toLane="0"/>
    <connection from="mainline" to="bottleneck" fromLane="1" toLane="1"/>
    <connection from="mainline" to="bottleneck" fromLane="2" toLane="2"/>
    <connection from="mainline" to="bottleneck" fromLane="3" toLane="3"/>
    <connection from="mainline" to="bottleneck" fromLane="4" toLane="4"/>
</connections>
