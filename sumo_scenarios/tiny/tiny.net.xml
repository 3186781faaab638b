<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-12T08:36:17.886624+00:00 by Eclipse SUMO netconvert 1.28.0
<netconvertConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <node-files value="tiny.nod.xml"/>
        <edge-files value="tiny.edg.xml"/>
    </input>

    <output>
        <output-file value="tiny.net.xml"/>
    </output>

    <processing>
        <offset.disable-normalization value="true"/>
    </processing>

    <report>
        <no-warnings value="true"/>
    </report>

</netconvertConfiguration>
-->

<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.00,0.00" convBoundary="0.00,0.00,300.00,0.00" origBoundary="0.00,0.00,300.00,0.00" projParameter="!"/>

    <edge id="AB" from="A" to="B" priority="-1" spreadType="center">
        <lane id="AB_0" index="0" speed="13.89" length="300.00" width="3.50" shape="0.00,-1.75 300.00,-1.75"/>
        <lane id="AB_1" index="1" speed="13.89" length="300.00" width="3.50" shape="0.00,1.75 300.00,1.75"/>
    </edge>

    <junction id="A" type="dead_end" x="0.00" y="0.00" incLanes="" intLanes="" shape="0.00,3.50 0.00,-3.50"/>
    <junction id="B" type="dead_end" x="300.00" y="0.00" incLanes="AB_0 AB_1" intLanes="" shape="300.00,-3.50 300.00,3.50"/>

</net>
