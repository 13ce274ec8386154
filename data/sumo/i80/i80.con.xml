<?xml version="1.0" encoding="UTF-8"?>
<connections>
    <connection from="onramp"   to="accel"    fromLane="0" toLane="0"/>
    <connection from="upstream" to="accel"    fromLane="0" toLane="1"/>
    <connection from="upstream" to="accel"    fromLane="1" toLane="2"/>
    <connection from="upstream" to="accel"    fromLane="2" toLane="3"/>
    <connection from="upstream" to="accel"    fromLane="3" toLane="4"/>
    <connection from="upstream" to="accel"    fromLane="4" toLane="5"/>
    <connection from="upstream" to="accel"    fromLane="5" toLane="6"/>
    <connection from="accel"    to="mainline" fromLane="1" toLane="0"/>
    <connection from="accel"    to="mainline" fromLane="2" toLane="1"/>
    <connection from="accel"    to="mainline" fromLane="3" toLane="2"/>
    <connection from="accel"    to="mainline" fromLane="4" toLane="3"/>
    <connection from="accel"    to="mainline" fromLane="5" toLane="4"/>
    <connection from="accel"    to="mainline" fromLane="6" toLane="5"/>
    <connection from="mainline" to="bottleneck" fromLane="0" toLane="0"/>
    <connection from="mainline" to="bottleneck" fromLane="1" toLane="0"/>
    <connection from="mainline" to="bottleneck" fromLane="2" toLane="1"/>
    <connection from="mainline" to="bottleneck" fromLane="3" toLane="2"/>
    <connection from="mainline" to="bottleneck" fromLane="4" toLane="3"/>
    <connection from="mainline" to="bottleneck" fromLane="5" toLane="4"/>
</connections>
