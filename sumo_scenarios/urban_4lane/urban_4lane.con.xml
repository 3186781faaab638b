<connections>
    <connection from="WJ1" to="J1ME" fromLane="0" toLane="1"/>
    <connection from="WJ1" to="J1ME" fromLane="1" toLane="2"/>
    <connection from="WJ1" to="J1ME" fromLane="2" toLane="3"/>
    <connection from="WJ1" to="J1ME" fromLane="3" toLane="4"/>
    <connection from="WJ1" to="J1S1" fromLane="0" toLane="0"/>
    <connection from="S1J1" to="J1ME" fromLane="0" toLane="0"/>
    <connection from="J1ME" to="MEJ2" fromLane="1" toLane="0"/>
    <connection from="J1ME" to="MEJ2" fromLane="2" toLane="1"/>
    <connection from="J1ME" to="MEJ2" fromLane="3" toLane="2"/>
    <connection from="J1ME" to="MEJ2" fromLane="4" toLane="3"/>
    <connection from="EJ3" to="J3MW" fromLane="0" toLane="1"/>
    <connection from="EJ3" to="J3MW" fromLane="1" toLane="2"/>
    <connection from="EJ3" to="J3MW" fromLane="2" toLane="3"/>
    <connection from="EJ3" to="J3MW" fromLane="3" toLane="4"/>
    <connection from="EJ3" to="J3N3" fromLane="0" toLane="0"/>
    <connection from="N3J3" to="J3MW" fromLane="0" toLane="0"/>
    <connection from="J3MW" to="MWJ2" fromLane="1" toLane="0"/>
    <connection from="J3MW" to="MWJ2" fromLane="2" toLane="1"/>
    <connection from="J3MW" to="MWJ2" fromLane="3" toLane="2"/>
    <connection from="J3MW" to="MWJ2" fromLane="4" toLane="3"/>
</connections>
