<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-17T04:55:09.954068+00:00 by Eclipse SUMO netconvert 1.28.0
<netconvertConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <node-files value="urban_4lane.nod.xml"/>
        <edge-files value="urban_4lane.edg.xml"/>
        <connection-files value="urban_4lane.con.xml"/>
    </input>

    <output>
        <output-file value="urban_4lane.net.xml"/>
    </output>

    <processing>
        <offset.disable-normalization value="true"/>
    </processing>

    <tls_building>
        <tls.default-type value="actuated"/>
    </tls_building>

    <junctions>
        <no-turnarounds value="true"/>
        <junctions.corner-detail value="5"/>
    </junctions>

    <report>
        <no-warnings value="true"/>
    </report>

</netconvertConfiguration>
-->

<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.00,0.00" convBoundary="0.00,-150.00,1000.00,150.00" origBoundary="0.00,-150.00,1000.00,150.00" projParameter="!"/>

    <edge id=":J1_0" function="internal">
        <lane id=":J1_0_0" index="0" speed="6.68" length="9.48" width="4.00" shape="248.25,20.00 247.89,17.38 246.81,15.50 245.02,14.38 242.50,14.00"/>
        <lane id=":J1_0_1" index="1" speed="7.68" length="12.88" width="4.00" shape="248.25,20.00 247.89,15.62 246.81,12.50 245.02,10.62 242.50,10.00"/>
    </edge>
    <edge id=":J1_2" function="internal">
        <lane id=":J1_2_0" index="0" speed="13.89" length="44.00" width="3.50" shape="248.25,20.00 248.25,-24.00"/>
    </edge>
    <edge id=":J1_3" function="internal">
        <lane id=":J1_3_0" index="0" speed="11.39" length="29.73" width="4.00" shape="248.25,20.00 248.83,8.62 250.56,0.50 253.45,-4.38 257.50,-6.00"/>
        <lane id=":J1_3_1" index="1" speed="10.69" length="26.04" width="4.00" shape="248.25,20.00 248.83,10.38 250.56,3.50 253.45,-0.62 257.50,-2.00"/>
    </edge>
    <edge id=":J1_5" function="internal">
        <lane id=":J1_5_0" index="0" speed="6.73" length="9.48" width="3.50" shape="257.50,14.00 254.98,14.38 253.19,15.50 252.11,17.38 251.75,20.00"/>
    </edge>
    <edge id=":J1_6" function="internal">
        <lane id=":J1_6_0" index="0" speed="13.89" length="15.00" width="4.00" shape="257.50,14.00 242.50,14.00"/>
        <lane id=":J1_6_1" index="1" speed="13.89" length="15.00" width="4.00" shape="257.50,10.00 242.50,10.00"/>
        <lane id=":J1_6_2" index="2" speed="13.89" length="15.00" width="4.00" shape="257.50,6.00 242.50,6.00"/>
        <lane id=":J1_6_3" index="3" speed="13.89" length="15.00" width="4.00" shape="257.50,2.00 242.50,2.00"/>
    </edge>
    <edge id=":J1_10" function="internal">
        <lane id=":J1_10_0" index="0" speed="11.42" length="3.13" width="3.50" shape="257.50,2.00 254.60,0.84"/>
    </edge>
    <edge id=":J1_17" function="internal">
        <lane id=":J1_17_0" index="0" speed="11.42" length="26.60" width="3.50" shape="254.60,0.84 253.45,0.38 250.56,-4.50 248.83,-12.62 248.25,-24.00"/>
    </edge>
    <edge id=":J1_11" function="internal">
        <lane id=":J1_11_0" index="0" speed="6.68" length="9.48" width="4.00" shape="251.75,-24.00 252.11,-21.38 253.19,-19.50 254.98,-18.38 257.50,-18.00"/>
    </edge>
    <edge id=":J1_12" function="internal">
        <lane id=":J1_12_0" index="0" speed="7.72" length="12.88" width="3.50" shape="242.50,-14.00 245.02,-14.62 246.81,-16.50 247.89,-19.62 248.25,-24.00"/>
    </edge>
    <edge id=":J1_13" function="internal">
        <lane id=":J1_13_0" index="0" speed="13.89" length="15.00" width="4.00" shape="242.50,-14.00 257.50,-14.00"/>
        <lane id=":J1_13_1" index="1" speed="13.89" length="15.00" width="4.00" shape="242.50,-10.00 257.50,-10.00"/>
        <lane id=":J1_13_2" index="2" speed="13.89" length="15.00" width="4.00" shape="242.50,-6.00 257.50,-6.00"/>
        <lane id=":J1_13_3" index="3" speed="13.89" length="15.00" width="4.00" shape="242.50,-2.00 257.50,-2.00"/>
    </edge>
    <edge id=":J2_0" function="internal">
        <lane id=":J2_0_0" index="0" speed="6.68" length="9.48" width="4.00" shape="498.25,20.00 497.89,17.38 496.81,15.50 495.02,14.38 492.50,14.00"/>
    </edge>
    <edge id=":J2_1" function="internal">
        <lane id=":J2_1_0" index="0" speed="13.89" length="40.00" width="3.50" shape="498.25,20.00 498.25,-20.00"/>
    </edge>
    <edge id=":J2_2" function="internal">
        <lane id=":J2_2_0" index="0" speed="10.69" length="10.70" width="4.00" shape="498.25,20.00 498.83,10.38 499.09,9.35"/>
    </edge>
    <edge id=":J2_18" function="internal">
        <lane id=":J2_18_0" index="0" speed="10.69" length="15.35" width="4.00" shape="499.09,9.35 500.56,3.50 503.45,-0.62 507.50,-2.00"/>
    </edge>
    <edge id=":J2_3" function="internal">
        <lane id=":J2_3_0" index="0" speed="6.73" length="9.48" width="3.50" shape="507.50,14.00 504.98,14.38 503.19,15.50 502.11,17.38 501.75,20.00"/>
    </edge>
    <edge id=":J2_4" function="internal">
        <lane id=":J2_4_0" index="0" speed="13.89" length="15.00" width="4.00" shape="507.50,14.00 492.50,14.00"/>
        <lane id=":J2_4_1" index="1" speed="13.89" length="15.00" width="4.00" shape="507.50,10.00 492.50,10.00"/>
        <lane id=":J2_4_2" index="2" speed="13.89" length="15.00" width="4.00" shape="507.50,6.00 492.50,6.00"/>
        <lane id=":J2_4_3" index="3" speed="13.89" length="15.00" width="4.00" shape="507.50,2.00 492.50,2.00"/>
    </edge>
    <edge id=":J2_8" function="internal">
        <lane id=":J2_8_0" index="0" speed="10.72" length="3.57" width="3.50" shape="507.50,2.00 504.12,0.85"/>
    </edge>
    <edge id=":J2_19" function="internal">
        <lane id=":J2_19_0" index="0" speed="10.72" length="22.48" width="3.50" shape="504.12,0.85 503.45,0.62 500.56,-3.50 498.83,-10.38 498.25,-20.00"/>
    </edge>
    <edge id=":J2_9" function="internal">
        <lane id=":J2_9_0" index="0" speed="6.68" length="9.48" width="4.00" shape="501.75,-20.00 502.11,-17.38 503.19,-15.50 504.98,-14.38 507.50,-14.00"/>
    </edge>
    <edge id=":J2_10" function="internal">
        <lane id=":J2_10_0" index="0" speed="13.89" length="40.00" width="3.50" shape="501.75,-20.00 501.75,20.00"/>
    </edge>
    <edge id=":J2_11" function="internal">
        <lane id=":J2_11_0" index="0" speed="10.69" length="10.70" width="4.00" shape="501.75,-20.00 501.17,-10.38 500.91,-9.35"/>
    </edge>
    <edge id=":J2_20" function="internal">
        <lane id=":J2_20_0" index="0" speed="10.69" length="15.35" width="4.00" shape="500.91,-9.35 499.44,-3.50 496.55,0.62 492.50,2.00"/>
    </edge>
    <edge id=":J2_12" function="internal">
        <lane id=":J2_12_0" index="0" speed="6.73" length="9.48" width="3.50" shape="492.50,-14.00 495.02,-14.38 496.81,-15.50 497.89,-17.38 498.25,-20.00"/>
    </edge>
    <edge id=":J2_13" function="internal">
        <lane id=":J2_13_0" index="0" speed="13.89" length="15.00" width="4.00" shape="492.50,-14.00 507.50,-14.00"/>
        <lane id=":J2_13_1" index="1" speed="13.89" length="15.00" width="4.00" shape="492.50,-10.00 507.50,-10.00"/>
        <lane id=":J2_13_2" index="2" speed="13.89" length="15.00" width="4.00" shape="492.50,-6.00 507.50,-6.00"/>
        <lane id=":J2_13_3" index="3" speed="13.89" length="15.00" width="4.00" shape="492.50,-2.00 507.50,-2.00"/>
    </edge>
    <edge id=":J2_17" function="internal">
        <lane id=":J2_17_0" index="0" speed="10.72" length="3.57" width="3.50" shape="492.50,-2.00 495.88,-0.85"/>
    </edge>
    <edge id=":J2_21" function="internal">
        <lane id=":J2_21_0" index="0" speed="10.72" length="22.48" width="3.50" shape="495.88,-0.85 496.55,-0.62 499.44,3.50 501.17,10.38 501.75,20.00"/>
    </edge>
    <edge id=":J3_0" function="internal">
        <lane id=":J3_0_0" index="0" speed="6.68" length="9.48" width="4.00" shape="748.25,24.00 747.89,21.38 746.81,19.50 745.02,18.38 742.50,18.00"/>
    </edge>
    <edge id=":J3_1" function="internal">
        <lane id=":J3_1_0" index="0" speed="7.72" length="12.88" width="3.50" shape="757.50,14.00 754.98,14.62 753.19,16.50 752.11,19.62 751.75,24.00"/>
    </edge>
    <edge id=":J3_2" function="internal">
        <lane id=":J3_2_0" index="0" speed="13.89" length="15.00" width="4.00" shape="757.50,14.00 742.50,14.00"/>
        <lane id=":J3_2_1" index="1" speed="13.89" length="15.00" width="4.00" shape="757.50,10.00 742.50,10.00"/>
        <lane id=":J3_2_2" index="2" speed="13.89" length="15.00" width="4.00" shape="757.50,6.00 742.50,6.00"/>
        <lane id=":J3_2_3" index="3" speed="13.89" length="15.00" width="4.00" shape="757.50,2.00 742.50,2.00"/>
    </edge>
    <edge id=":J3_6" function="internal">
        <lane id=":J3_6_0" index="0" speed="6.68" length="9.48" width="4.00" shape="751.75,-20.00 752.11,-17.38 753.19,-15.50 754.98,-14.38 757.50,-14.00"/>
        <lane id=":J3_6_1" index="1" speed="7.68" length="12.88" width="4.00" shape="751.75,-20.00 752.11,-15.62 753.19,-12.50 754.98,-10.62 757.50,-10.00"/>
    </edge>
    <edge id=":J3_8" function="internal">
        <lane id=":J3_8_0" index="0" speed="13.89" length="44.00" width="3.50" shape="751.75,-20.00 751.75,24.00"/>
    </edge>
    <edge id=":J3_9" function="internal">
        <lane id=":J3_9_0" index="0" speed="11.39" length="29.73" width="4.00" shape="751.75,-20.00 751.17,-8.62 749.44,-0.50 746.55,4.38 742.50,6.00"/>
        <lane id=":J3_9_1" index="1" speed="10.69" length="26.04" width="4.00" shape="751.75,-20.00 751.17,-10.38 749.44,-3.50 746.55,0.62 742.50,2.00"/>
    </edge>
    <edge id=":J3_11" function="internal">
        <lane id=":J3_11_0" index="0" speed="6.73" length="9.48" width="3.50" shape="742.50,-14.00 745.02,-14.38 746.81,-15.50 747.89,-17.38 748.25,-20.00"/>
    </edge>
    <edge id=":J3_12" function="internal">
        <lane id=":J3_12_0" index="0" speed="13.89" length="15.00" width="4.00" shape="742.50,-14.00 757.50,-14.00"/>
        <lane id=":J3_12_1" index="1" speed="13.89" length="15.00" width="4.00" shape="742.50,-10.00 757.50,-10.00"/>
        <lane id=":J3_12_2" index="2" speed="13.89" length="15.00" width="4.00" shape="742.50,-6.00 757.50,-6.00"/>
        <lane id=":J3_12_3" index="3" speed="13.89" length="15.00" width="4.00" shape="742.50,-2.00 757.50,-2.00"/>
    </edge>
    <edge id=":J3_16" function="internal">
        <lane id=":J3_16_0" index="0" speed="11.42" length="3.13" width="3.50" shape="742.50,-2.00 745.40,-0.84"/>
    </edge>
    <edge id=":J3_17" function="internal">
        <lane id=":J3_17_0" index="0" speed="11.42" length="26.60" width="3.50" shape="745.40,-0.84 746.55,-0.38 749.44,4.50 751.17,12.62 751.75,24.00"/>
    </edge>
    <edge id=":ME_0" function="internal">
        <lane id=":ME_0_0" index="0" speed="13.89" length="8.00" width="4.00" shape="396.00,-14.00 404.00,-14.00"/>
        <lane id=":ME_0_1" index="1" speed="13.89" length="8.00" width="4.00" shape="396.00,-10.00 404.00,-10.00"/>
        <lane id=":ME_0_2" index="2" speed="13.89" length="8.00" width="4.00" shape="396.00,-6.00 404.00,-6.00"/>
        <lane id=":ME_0_3" index="3" speed="13.89" length="8.00" width="4.00" shape="396.00,-2.00 404.00,-2.00"/>
    </edge>
    <edge id=":MW_0" function="internal">
        <lane id=":MW_0_0" index="0" speed="13.89" length="8.00" width="4.00" shape="604.00,14.00 596.00,14.00"/>
        <lane id=":MW_0_1" index="1" speed="13.89" length="8.00" width="4.00" shape="604.00,10.00 596.00,10.00"/>
        <lane id=":MW_0_2" index="2" speed="13.89" length="8.00" width="4.00" shape="604.00,6.00 596.00,6.00"/>
        <lane id=":MW_0_3" index="3" speed="13.89" length="8.00" width="4.00" shape="604.00,2.00 596.00,2.00"/>
    </edge>

    <edge id="EJ3" from="E" to="J3" priority="3">
        <lane id="EJ3_0" index="0" speed="13.89" length="242.50" width="4.00" shape="1000.00,14.00 757.50,14.00"/>
        <lane id="EJ3_1" index="1" speed="13.89" length="242.50" width="4.00" shape="1000.00,10.00 757.50,10.00"/>
        <lane id="EJ3_2" index="2" speed="13.89" length="242.50" width="4.00" shape="1000.00,6.00 757.50,6.00"/>
        <lane id="EJ3_3" index="3" speed="13.89" length="242.50" width="4.00" shape="1000.00,2.00 757.50,2.00"/>
    </edge>
    <edge id="J1ME" from="J1" to="ME" priority="3">
        <lane id="J1ME_0" index="0" speed="13.89" length="138.50" width="4.00" shape="257.50,-18.00 396.00,-18.00"/>
        <lane id="J1ME_1" index="1" speed="13.89" length="138.50" width="4.00" shape="257.50,-14.00 396.00,-14.00"/>
        <lane id="J1ME_2" index="2" speed="13.89" length="138.50" width="4.00" shape="257.50,-10.00 396.00,-10.00"/>
        <lane id="J1ME_3" index="3" speed="13.89" length="138.50" width="4.00" shape="257.50,-6.00 396.00,-6.00"/>
        <lane id="J1ME_4" index="4" speed="13.89" length="138.50" width="4.00" shape="257.50,-2.00 396.00,-2.00"/>
    </edge>
    <edge id="J1N1" from="J1" to="N1" priority="1">
        <lane id="J1N1_0" index="0" speed="13.89" length="130.00" width="3.50" shape="251.75,20.00 251.75,150.00"/>
    </edge>
    <edge id="J1S1" from="J1" to="S1" priority="1">
        <lane id="J1S1_0" index="0" speed="13.89" length="126.00" width="3.50" shape="248.25,-24.00 248.25,-150.00"/>
    </edge>
    <edge id="J1W" from="J1" to="W" priority="3">
        <lane id="J1W_0" index="0" speed="13.89" length="242.50" width="4.00" shape="242.50,14.00 0.00,14.00"/>
        <lane id="J1W_1" index="1" speed="13.89" length="242.50" width="4.00" shape="242.50,10.00 0.00,10.00"/>
        <lane id="J1W_2" index="2" speed="13.89" length="242.50" width="4.00" shape="242.50,6.00 0.00,6.00"/>
        <lane id="J1W_3" index="3" speed="13.89" length="242.50" width="4.00" shape="242.50,2.00 0.00,2.00"/>
    </edge>
    <edge id="J2J1" from="J2" to="J1" priority="3">
        <lane id="J2J1_0" index="0" speed="13.89" length="235.00" width="4.00" shape="492.50,14.00 257.50,14.00"/>
        <lane id="J2J1_1" index="1" speed="13.89" length="235.00" width="4.00" shape="492.50,10.00 257.50,10.00"/>
        <lane id="J2J1_2" index="2" speed="13.89" length="235.00" width="4.00" shape="492.50,6.00 257.50,6.00"/>
        <lane id="J2J1_3" index="3" speed="13.89" length="235.00" width="4.00" shape="492.50,2.00 257.50,2.00"/>
    </edge>
    <edge id="J2J3" from="J2" to="J3" priority="3">
        <lane id="J2J3_0" index="0" speed="13.89" length="235.00" width="4.00" shape="507.50,-14.00 742.50,-14.00"/>
        <lane id="J2J3_1" index="1" speed="13.89" length="235.00" width="4.00" shape="507.50,-10.00 742.50,-10.00"/>
        <lane id="J2J3_2" index="2" speed="13.89" length="235.00" width="4.00" shape="507.50,-6.00 742.50,-6.00"/>
        <lane id="J2J3_3" index="3" speed="13.89" length="235.00" width="4.00" shape="507.50,-2.00 742.50,-2.00"/>
    </edge>
    <edge id="J2N2" from="J2" to="N2" priority="1">
        <lane id="J2N2_0" index="0" speed="13.89" length="130.00" width="3.50" shape="501.75,20.00 501.75,150.00"/>
    </edge>
    <edge id="J2S2" from="J2" to="S2" priority="1">
        <lane id="J2S2_0" index="0" speed="13.89" length="130.00" width="3.50" shape="498.25,-20.00 498.25,-150.00"/>
    </edge>
    <edge id="J3E" from="J3" to="E" priority="3">
        <lane id="J3E_0" index="0" speed="13.89" length="242.50" width="4.00" shape="757.50,-14.00 1000.00,-14.00"/>
        <lane id="J3E_1" index="1" speed="13.89" length="242.50" width="4.00" shape="757.50,-10.00 1000.00,-10.00"/>
        <lane id="J3E_2" index="2" speed="13.89" length="242.50" width="4.00" shape="757.50,-6.00 1000.00,-6.00"/>
        <lane id="J3E_3" index="3" speed="13.89" length="242.50" width="4.00" shape="757.50,-2.00 1000.00,-2.00"/>
    </edge>
    <edge id="J3MW" from="J3" to="MW" priority="3">
        <lane id="J3MW_0" index="0" speed="13.89" length="138.50" width="4.00" shape="742.50,18.00 604.00,18.00"/>
        <lane id="J3MW_1" index="1" speed="13.89" length="138.50" width="4.00" shape="742.50,14.00 604.00,14.00"/>
        <lane id="J3MW_2" index="2" speed="13.89" length="138.50" width="4.00" shape="742.50,10.00 604.00,10.00"/>
        <lane id="J3MW_3" index="3" speed="13.89" length="138.50" width="4.00" shape="742.50,6.00 604.00,6.00"/>
        <lane id="J3MW_4" index="4" speed="13.89" length="138.50" width="4.00" shape="742.50,2.00 604.00,2.00"/>
    </edge>
    <edge id="J3N3" from="J3" to="N3" priority="1">
        <lane id="J3N3_0" index="0" speed="13.89" length="126.00" width="3.50" shape="751.75,24.00 751.75,150.00"/>
    </edge>
    <edge id="J3S3" from="J3" to="S3" priority="1">
        <lane id="J3S3_0" index="0" speed="13.89" length="130.00" width="3.50" shape="748.25,-20.00 748.25,-150.00"/>
    </edge>
    <edge id="MEJ2" from="ME" to="J2" priority="3">
        <lane id="MEJ2_0" index="0" speed="13.89" length="88.50" width="4.00" shape="404.00,-14.00 492.50,-14.00"/>
        <lane id="MEJ2_1" index="1" speed="13.89" length="88.50" width="4.00" shape="404.00,-10.00 492.50,-10.00"/>
        <lane id="MEJ2_2" index="2" speed="13.89" length="88.50" width="4.00" shape="404.00,-6.00 492.50,-6.00"/>
        <lane id="MEJ2_3" index="3" speed="13.89" length="88.50" width="4.00" shape="404.00,-2.00 492.50,-2.00"/>
    </edge>
    <edge id="MWJ2" from="MW" to="J2" priority="3">
        <lane id="MWJ2_0" index="0" speed="13.89" length="88.50" width="4.00" shape="596.00,14.00 507.50,14.00"/>
        <lane id="MWJ2_1" index="1" speed="13.89" length="88.50" width="4.00" shape="596.00,10.00 507.50,10.00"/>
        <lane id="MWJ2_2" index="2" speed="13.89" length="88.50" width="4.00" shape="596.00,6.00 507.50,6.00"/>
        <lane id="MWJ2_3" index="3" speed="13.89" length="88.50" width="4.00" shape="596.00,2.00 507.50,2.00"/>
    </edge>
    <edge id="N1J1" from="N1" to="J1" priority="1">
        <lane id="N1J1_0" index="0" speed="13.89" length="130.00" width="3.50" shape="248.25,150.00 248.25,20.00"/>
    </edge>
    <edge id="N2J2" from="N2" to="J2" priority="1">
        <lane id="N2J2_0" index="0" speed="13.89" length="130.00" width="3.50" shape="498.25,150.00 498.25,20.00"/>
    </edge>
    <edge id="N3J3" from="N3" to="J3" priority="1">
        <lane id="N3J3_0" index="0" speed="13.89" length="126.00" width="3.50" shape="748.25,150.00 748.25,24.00"/>
    </edge>
    <edge id="S1J1" from="S1" to="J1" priority="1">
        <lane id="S1J1_0" index="0" speed="13.89" length="126.00" width="3.50" shape="251.75,-150.00 251.75,-24.00"/>
    </edge>
    <edge id="S2J2" from="S2" to="J2" priority="1">
        <lane id="S2J2_0" index="0" speed="13.89" length="130.00" width="3.50" shape="501.75,-150.00 501.75,-20.00"/>
    </edge>
    <edge id="S3J3" from="S3" to="J3" priority="1">
        <lane id="S3J3_0" index="0" speed="13.89" length="130.00" width="3.50" shape="751.75,-150.00 751.75,-20.00"/>
    </edge>
    <edge id="WJ1" from="W" to="J1" priority="3">
        <lane id="WJ1_0" index="0" speed="13.89" length="242.50" width="4.00" shape="0.00,-14.00 242.50,-14.00"/>
        <lane id="WJ1_1" index="1" speed="13.89" length="242.50" width="4.00" shape="0.00,-10.00 242.50,-10.00"/>
        <lane id="WJ1_2" index="2" speed="13.89" length="242.50" width="4.00" shape="0.00,-6.00 242.50,-6.00"/>
        <lane id="WJ1_3" index="3" speed="13.89" length="242.50" width="4.00" shape="0.00,-2.00 242.50,-2.00"/>
    </edge>

    <tlLogic id="J2" type="actuated" programID="0" offset="0">
        <phase duration="42" state="rrrGGGGGgrrrGGGGGg" minDur="5" maxDur="50"/>
        <phase duration="3"  state="rrryyyyyyrrryyyyyy"/>
        <phase duration="42" state="GGgrrrrrrGGgrrrrrr" minDur="5" maxDur="50"/>
        <phase duration="3"  state="yyyrrrrrryyyrrrrrr"/>
    </tlLogic>

    <junction id="E" type="dead_end" x="1000.00" y="0.00" incLanes="J3E_0 J3E_1 J3E_2 J3E_3" intLanes="" shape="1000.00,0.00 1000.00,-16.00 1000.00,0.00"/>
    <junction id="J1" type="priority" x="250.00" y="0.00" incLanes="N1J1_0 J2J1_0 J2J1_1 J2J1_2 J2J1_3 S1J1_0 WJ1_0 WJ1_1 WJ1_2 WJ1_3" intLanes=":J1_0_0 :J1_0_1 :J1_2_0 :J1_3_0 :J1_3_1 :J1_5_0 :J1_6_0 :J1_6_1 :J1_6_2 :J1_6_3 :J1_17_0 :J1_11_0 :J1_12_0 :J1_13_0 :J1_13_1 :J1_13_2 :J1_13_3" shape="246.50,20.00 253.50,20.00 253.94,17.78 254.50,17.00 255.28,16.44 256.28,16.11 257.50,16.00 257.50,-20.00 255.28,-20.44 254.50,-21.00 253.94,-21.78 253.61,-22.78 253.50,-24.00 246.50,-24.00 246.39,-21.56 246.06,-19.56 245.50,-18.00 244.72,-16.89 243.72,-16.22 242.50,-16.00 242.50,16.00 244.72,16.44 245.50,17.00 246.06,17.78 246.39,18.78">
        <request index="0"  response="00000001111000000" foes="00000001111000000" cont="0"/>
        <request index="1"  response="00000001111000000" foes="00000001111000000" cont="0"/>
        <request index="2"  response="11111011111000000" foes="11111011111000000" cont="0"/>
        <request index="3"  response="11110011111000000" foes="11110011111000000" cont="0"/>
        <request index="4"  response="11110011111000000" foes="11110011111000000" cont="0"/>
        <request index="5"  response="00000000000000000" foes="00000000000000000" cont="0"/>
        <request index="6"  response="00000000000000000" foes="00000000000011111" cont="0"/>
        <request index="7"  response="00000000000000000" foes="00000000000011111" cont="0"/>
        <request index="8"  response="00000000000000000" foes="00000000000011111" cont="0"/>
        <request index="9"  response="00000000000000000" foes="00000000000011111" cont="0"/>
        <request index="10" response="11111000000000000" foes="11111000000011100" cont="1"/>
        <request index="11" response="00000000000000000" foes="00000000000000000" cont="0"/>
        <request index="12" response="00000000000000000" foes="00000010000000100" cont="0"/>
        <request index="13" response="00000000000000000" foes="00000010000011100" cont="0"/>
        <request index="14" response="00000000000000000" foes="00000010000011100" cont="0"/>
        <request index="15" response="00000000000000000" foes="00000010000011100" cont="0"/>
        <request index="16" response="00000000000000000" foes="00000010000011100" cont="0"/>
    </junction>
    <junction id="J2" type="traffic_light" x="500.00" y="0.00" incLanes="N2J2_0 MWJ2_0 MWJ2_1 MWJ2_2 MWJ2_3 S2J2_0 MEJ2_0 MEJ2_1 MEJ2_2 MEJ2_3" intLanes=":J2_0_0 :J2_1_0 :J2_18_0 :J2_3_0 :J2_4_0 :J2_4_1 :J2_4_2 :J2_4_3 :J2_19_0 :J2_9_0 :J2_10_0 :J2_20_0 :J2_12_0 :J2_13_0 :J2_13_1 :J2_13_2 :J2_13_3 :J2_21_0" shape="496.50,20.00 503.50,20.00 503.94,17.78 504.50,17.00 505.28,16.44 506.28,16.11 507.50,16.00 507.50,-16.00 505.28,-16.44 504.50,-17.00 503.94,-17.78 503.61,-18.78 503.50,-20.00 496.50,-20.00 496.06,-17.78 495.50,-17.00 494.72,-16.44 493.72,-16.11 492.50,-16.00 492.50,16.00 494.72,16.44 495.50,17.00 496.06,17.78 496.39,18.78">
        <request index="0"  response="000000000011110000" foes="000000000011110000" cont="0"/>
        <request index="1"  response="111111000111110000" foes="111111100111110000" cont="0"/>
        <request index="2"  response="111110010111110000" foes="111110010111110000" cont="1"/>
        <request index="3"  response="000000000000000000" foes="100000010000000000" cont="0"/>
        <request index="4"  response="000000000000000100" foes="100000110000000111" cont="0"/>
        <request index="5"  response="000000000000000100" foes="100000110000000111" cont="0"/>
        <request index="6"  response="000000000000000100" foes="100000110000000111" cont="0"/>
        <request index="7"  response="000000100000000100" foes="100000110000000111" cont="0"/>
        <request index="8"  response="011111100000000100" foes="011111110000000110" cont="1"/>
        <request index="9"  response="011110000000000000" foes="011110000000000000" cont="0"/>
        <request index="10" response="111110000111111000" foes="111110000111111100" cont="0"/>
        <request index="11" response="111110000111110010" foes="111110000111110010" cont="1"/>
        <request index="12" response="000000000000000000" foes="000000000100000010" cont="0"/>
        <request index="13" response="000000100000000000" foes="000000111100000110" cont="0"/>
        <request index="14" response="000000100000000000" foes="000000111100000110" cont="0"/>
        <request index="15" response="000000100000000000" foes="000000111100000110" cont="0"/>
        <request index="16" response="000000100000000100" foes="000000111100000110" cont="0"/>
        <request index="17" response="000000100011111100" foes="000000110011111110" cont="1"/>
    </junction>
    <junction id="J3" type="priority" x="750.00" y="0.00" incLanes="N3J3_0 EJ3_0 EJ3_1 EJ3_2 EJ3_3 S3J3_0 J2J3_0 J2J3_1 J2J3_2 J2J3_3" intLanes=":J3_0_0 :J3_1_0 :J3_2_0 :J3_2_1 :J3_2_2 :J3_2_3 :J3_6_0 :J3_6_1 :J3_8_0 :J3_9_0 :J3_9_1 :J3_11_0 :J3_12_0 :J3_12_1 :J3_12_2 :J3_12_3 :J3_17_0" shape="746.50,24.00 753.50,24.00 753.61,21.56 753.94,19.56 754.50,18.00 755.28,16.89 756.28,16.22 757.50,16.00 757.50,-16.00 755.28,-16.44 754.50,-17.00 753.94,-17.78 753.61,-18.78 753.50,-20.00 746.50,-20.00 746.06,-17.78 745.50,-17.00 744.72,-16.44 743.72,-16.11 742.50,-16.00 742.50,20.00 744.72,20.44 745.50,21.00 746.06,21.78 746.39,22.78">
        <request index="0"  response="00000000000000000" foes="00000000000000000" cont="0"/>
        <request index="1"  response="00000000000000000" foes="10000000100000000" cont="0"/>
        <request index="2"  response="00000000000000000" foes="10000011100000000" cont="0"/>
        <request index="3"  response="00000000000000000" foes="10000011100000000" cont="0"/>
        <request index="4"  response="00000000000000000" foes="10000011100000000" cont="0"/>
        <request index="5"  response="00000000000000000" foes="10000011100000000" cont="0"/>
        <request index="6"  response="01111000000000000" foes="01111000000000000" cont="0"/>
        <request index="7"  response="01111000000000000" foes="01111000000000000" cont="0"/>
        <request index="8"  response="11111000000111110" foes="11111000000111110" cont="0"/>
        <request index="9"  response="11111000000111100" foes="11111000000111100" cont="0"/>
        <request index="10" response="11111000000111100" foes="11111000000111100" cont="0"/>
        <request index="11" response="00000000000000000" foes="00000000000000000" cont="0"/>
        <request index="12" response="00000000000000000" foes="00000011111000000" cont="0"/>
        <request index="13" response="00000000000000000" foes="00000011111000000" cont="0"/>
        <request index="14" response="00000000000000000" foes="00000011111000000" cont="0"/>
        <request index="15" response="00000000000000000" foes="00000011111000000" cont="0"/>
        <request index="16" response="00000000000111110" foes="00000011100111110" cont="1"/>
    </junction>
    <junction id="ME" type="priority" x="400.00" y="0.00" incLanes="J1ME_0 J1ME_1 J1ME_2 J1ME_3 J1ME_4" intLanes=":ME_0_0 :ME_0_1 :ME_0_2 :ME_0_3" shape="404.00,0.00 404.00,-16.00 400.93,-17.04 399.07,-18.96 397.83,-19.70 396.00,-20.00 396.00,0.00">
        <request index="0" response="0000" foes="0000" cont="0"/>
        <request index="1" response="0000" foes="0000" cont="0"/>
        <request index="2" response="0000" foes="0000" cont="0"/>
        <request index="3" response="0000" foes="0000" cont="0"/>
    </junction>
    <junction id="MW" type="priority" x="600.00" y="0.00" incLanes="J3MW_0 J3MW_1 J3MW_2 J3MW_3 J3MW_4" intLanes=":MW_0_0 :MW_0_1 :MW_0_2 :MW_0_3" shape="604.00,20.00 604.00,0.00 596.00,0.00 596.00,16.00 599.07,17.04 600.93,18.96 602.17,19.70">
        <request index="0" response="0000" foes="0000" cont="0"/>
        <request index="1" response="0000" foes="0000" cont="0"/>
        <request index="2" response="0000" foes="0000" cont="0"/>
        <request index="3" response="0000" foes="0000" cont="0"/>
    </junction>
    <junction id="N1" type="dead_end" x="250.00" y="150.00" incLanes="J1N1_0" intLanes="" shape="250.00,150.00 253.50,150.00 250.00,150.00"/>
    <junction id="N2" type="dead_end" x="500.00" y="150.00" incLanes="J2N2_0" intLanes="" shape="500.00,150.00 503.50,150.00 500.00,150.00"/>
    <junction id="N3" type="dead_end" x="750.00" y="150.00" incLanes="J3N3_0" intLanes="" shape="750.00,150.00 753.50,150.00 750.00,150.00"/>
    <junction id="S1" type="dead_end" x="250.00" y="-150.00" incLanes="J1S1_0" intLanes="" shape="250.00,-150.00 246.50,-150.00 250.00,-150.00"/>
    <junction id="S2" type="dead_end" x="500.00" y="-150.00" incLanes="J2S2_0" intLanes="" shape="500.00,-150.00 496.50,-150.00 500.00,-150.00"/>
    <junction id="S3" type="dead_end" x="750.00" y="-150.00" incLanes="J3S3_0" intLanes="" shape="750.00,-150.00 746.50,-150.00 750.00,-150.00"/>
    <junction id="W" type="dead_end" x="0.00" y="0.00" incLanes="J1W_0 J1W_1 J1W_2 J1W_3" intLanes="" shape="0.00,0.00 0.00,16.00 0.00,0.00"/>

    <junction id=":J1_17_0" type="internal" x="254.60" y="0.84" incLanes=":J1_10_0 WJ1_0 WJ1_1 WJ1_2 WJ1_3" intLanes=":J1_2_0 :J1_3_0 :J1_3_1 :J1_12_0 :J1_13_0 :J1_13_1 :J1_13_2 :J1_13_3"/>
    <junction id=":J2_18_0" type="internal" x="499.09" y="9.35" incLanes=":J2_2_0 S2J2_0" intLanes=":J2_4_0 :J2_4_1 :J2_4_2 :J2_4_3 :J2_8_0 :J2_9_0 :J2_10_0 :J2_13_0 :J2_13_1 :J2_13_2 :J2_13_3 :J2_17_0"/>
    <junction id=":J2_19_0" type="internal" x="504.12" y="0.85" incLanes=":J2_8_0 MEJ2_0 MEJ2_1 MEJ2_2 MEJ2_3" intLanes=":J2_1_0 :J2_2_0 :J2_10_0 :J2_11_0 :J2_12_0 :J2_13_0 :J2_13_1 :J2_13_2 :J2_13_3"/>
    <junction id=":J2_20_0" type="internal" x="500.91" y="-9.35" incLanes=":J2_11_0 N2J2_0" intLanes=":J2_0_0 :J2_1_0 :J2_4_0 :J2_4_1 :J2_4_2 :J2_4_3 :J2_8_0 :J2_13_0 :J2_13_1 :J2_13_2 :J2_13_3 :J2_17_0"/>
    <junction id=":J2_21_0" type="internal" x="495.88" y="-0.85" incLanes=":J2_17_0 MWJ2_0 MWJ2_1 MWJ2_2 MWJ2_3" intLanes=":J2_1_0 :J2_2_0 :J2_3_0 :J2_4_0 :J2_4_1 :J2_4_2 :J2_4_3 :J2_10_0 :J2_11_0"/>
    <junction id=":J3_17_0" type="internal" x="745.40" y="-0.84" incLanes=":J3_16_0 EJ3_0 EJ3_1 EJ3_2 EJ3_3" intLanes=":J3_1_0 :J3_2_0 :J3_2_1 :J3_2_2 :J3_2_3 :J3_8_0 :J3_9_0 :J3_9_1"/>

    <connection from="EJ3" to="J3N3" fromLane="0" toLane="0" via=":J3_1_0" dir="r" state="M"/>
    <connection from="EJ3" to="J3MW" fromLane="0" toLane="1" via=":J3_2_0" dir="s" state="M"/>
    <connection from="EJ3" to="J3MW" fromLane="1" toLane="2" via=":J3_2_1" dir="s" state="M"/>
    <connection from="EJ3" to="J3MW" fromLane="2" toLane="3" via=":J3_2_2" dir="s" state="M"/>
    <connection from="EJ3" to="J3MW" fromLane="3" toLane="4" via=":J3_2_3" dir="s" state="M"/>
    <connection from="J1ME" to="MEJ2" fromLane="1" toLane="0" via=":ME_0_0" dir="s" state="M"/>
    <connection from="J1ME" to="MEJ2" fromLane="2" toLane="1" via=":ME_0_1" dir="s" state="M"/>
    <connection from="J1ME" to="MEJ2" fromLane="3" toLane="2" via=":ME_0_2" dir="s" state="M"/>
    <connection from="J1ME" to="MEJ2" fromLane="4" toLane="3" via=":ME_0_3" dir="s" state="M"/>
    <connection from="J2J1" to="J1N1" fromLane="0" toLane="0" via=":J1_5_0" dir="r" state="M"/>
    <connection from="J2J1" to="J1W" fromLane="0" toLane="0" via=":J1_6_0" dir="s" state="M"/>
    <connection from="J2J1" to="J1W" fromLane="1" toLane="1" via=":J1_6_1" dir="s" state="M"/>
    <connection from="J2J1" to="J1W" fromLane="2" toLane="2" via=":J1_6_2" dir="s" state="M"/>
    <connection from="J2J1" to="J1W" fromLane="3" toLane="3" via=":J1_6_3" dir="s" state="M"/>
    <connection from="J2J1" to="J1S1" fromLane="3" toLane="0" via=":J1_10_0" dir="l" state="m"/>
    <connection from="J2J3" to="J3S3" fromLane="0" toLane="0" via=":J3_11_0" dir="r" state="M"/>
    <connection from="J2J3" to="J3E" fromLane="0" toLane="0" via=":J3_12_0" dir="s" state="M"/>
    <connection from="J2J3" to="J3E" fromLane="1" toLane="1" via=":J3_12_1" dir="s" state="M"/>
    <connection from="J2J3" to="J3E" fromLane="2" toLane="2" via=":J3_12_2" dir="s" state="M"/>
    <connection from="J2J3" to="J3E" fromLane="3" toLane="3" via=":J3_12_3" dir="s" state="M"/>
    <connection from="J2J3" to="J3N3" fromLane="3" toLane="0" via=":J3_16_0" dir="l" state="m"/>
    <connection from="J3MW" to="MWJ2" fromLane="1" toLane="0" via=":MW_0_0" dir="s" state="M"/>
    <connection from="J3MW" to="MWJ2" fromLane="2" toLane="1" via=":MW_0_1" dir="s" state="M"/>
    <connection from="J3MW" to="MWJ2" fromLane="3" toLane="2" via=":MW_0_2" dir="s" state="M"/>
    <connection from="J3MW" to="MWJ2" fromLane="4" toLane="3" via=":MW_0_3" dir="s" state="M"/>
    <connection from="MEJ2" to="J2S2" fromLane="0" toLane="0" via=":J2_12_0" tl="J2" linkIndex="12" dir="r" state="O"/>
    <connection from="MEJ2" to="J2J3" fromLane="0" toLane="0" via=":J2_13_0" tl="J2" linkIndex="13" dir="s" state="O"/>
    <connection from="MEJ2" to="J2J3" fromLane="1" toLane="1" via=":J2_13_1" tl="J2" linkIndex="14" dir="s" state="O"/>
    <connection from="MEJ2" to="J2J3" fromLane="2" toLane="2" via=":J2_13_2" tl="J2" linkIndex="15" dir="s" state="O"/>
    <connection from="MEJ2" to="J2J3" fromLane="3" toLane="3" via=":J2_13_3" tl="J2" linkIndex="16" dir="s" state="O"/>
    <connection from="MEJ2" to="J2N2" fromLane="3" toLane="0" via=":J2_17_0" tl="J2" linkIndex="17" dir="l" state="o"/>
    <connection from="MWJ2" to="J2N2" fromLane="0" toLane="0" via=":J2_3_0" tl="J2" linkIndex="3" dir="r" state="O"/>
    <connection from="MWJ2" to="J2J1" fromLane="0" toLane="0" via=":J2_4_0" tl="J2" linkIndex="4" dir="s" state="O"/>
    <connection from="MWJ2" to="J2J1" fromLane="1" toLane="1" via=":J2_4_1" tl="J2" linkIndex="5" dir="s" state="O"/>
    <connection from="MWJ2" to="J2J1" fromLane="2" toLane="2" via=":J2_4_2" tl="J2" linkIndex="6" dir="s" state="O"/>
    <connection from="MWJ2" to="J2J1" fromLane="3" toLane="3" via=":J2_4_3" tl="J2" linkIndex="7" dir="s" state="O"/>
    <connection from="MWJ2" to="J2S2" fromLane="3" toLane="0" via=":J2_8_0" tl="J2" linkIndex="8" dir="l" state="o"/>
    <connection from="N1J1" to="J1W" fromLane="0" toLane="0" via=":J1_0_0" dir="r" state="m"/>
    <connection from="N1J1" to="J1W" fromLane="0" toLane="1" via=":J1_0_1" dir="r" state="m"/>
    <connection from="N1J1" to="J1S1" fromLane="0" toLane="0" via=":J1_2_0" dir="s" state="m"/>
    <connection from="N1J1" to="J1ME" fromLane="0" toLane="3" via=":J1_3_0" dir="l" state="m"/>
    <connection from="N1J1" to="J1ME" fromLane="0" toLane="4" via=":J1_3_1" dir="l" state="m"/>
    <connection from="N2J2" to="J2J1" fromLane="0" toLane="0" via=":J2_0_0" tl="J2" linkIndex="0" dir="r" state="o"/>
    <connection from="N2J2" to="J2S2" fromLane="0" toLane="0" via=":J2_1_0" tl="J2" linkIndex="1" dir="s" state="o"/>
    <connection from="N2J2" to="J2J3" fromLane="0" toLane="3" via=":J2_2_0" tl="J2" linkIndex="2" dir="l" state="o"/>
    <connection from="N3J3" to="J3MW" fromLane="0" toLane="0" via=":J3_0_0" dir="r" state="M"/>
    <connection from="S1J1" to="J1ME" fromLane="0" toLane="0" via=":J1_11_0" dir="r" state="M"/>
    <connection from="S2J2" to="J2J3" fromLane="0" toLane="0" via=":J2_9_0" tl="J2" linkIndex="9" dir="r" state="o"/>
    <connection from="S2J2" to="J2N2" fromLane="0" toLane="0" via=":J2_10_0" tl="J2" linkIndex="10" dir="s" state="o"/>
    <connection from="S2J2" to="J2J1" fromLane="0" toLane="3" via=":J2_11_0" tl="J2" linkIndex="11" dir="l" state="o"/>
    <connection from="S3J3" to="J3E" fromLane="0" toLane="0" via=":J3_6_0" dir="r" state="m"/>
    <connection from="S3J3" to="J3E" fromLane="0" toLane="1" via=":J3_6_1" dir="r" state="m"/>
    <connection from="S3J3" to="J3N3" fromLane="0" toLane="0" via=":J3_8_0" dir="s" state="m"/>
    <connection from="S3J3" to="J3MW" fromLane="0" toLane="3" via=":J3_9_0" dir="l" state="m"/>
    <connection from="S3J3" to="J3MW" fromLane="0" toLane="4" via=":J3_9_1" dir="l" state="m"/>
    <connection from="WJ1" to="J1S1" fromLane="0" toLane="0" via=":J1_12_0" dir="r" state="M"/>
    <connection from="WJ1" to="J1ME" fromLane="0" toLane="1" via=":J1_13_0" dir="s" state="M"/>
    <connection from="WJ1" to="J1ME" fromLane="1" toLane="2" via=":J1_13_1" dir="s" state="M"/>
    <connection from="WJ1" to="J1ME" fromLane="2" toLane="3" via=":J1_13_2" dir="s" state="M"/>
    <connection from="WJ1" to="J1ME" fromLane="3" toLane="4" via=":J1_13_3" dir="s" state="M"/>

    <connection from=":J1_0" to="J1W" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":J1_0" to="J1W" fromLane="1" toLane="1" dir="r" state="M"/>
    <connection from=":J1_2" to="J1S1" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":J1_3" to="J1ME" fromLane="0" toLane="3" dir="l" state="M"/>
    <connection from=":J1_3" to="J1ME" fromLane="1" toLane="4" dir="l" state="M"/>
    <connection from=":J1_5" to="J1N1" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":J1_6" to="J1W" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":J1_6" to="J1W" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":J1_6" to="J1W" fromLane="2" toLane="2" dir="s" state="M"/>
    <connection from=":J1_6" to="J1W" fromLane="3" toLane="3" dir="s" state="M"/>
    <connection from=":J1_10" to="J1S1" fromLane="0" toLane="0" via=":J1_17_0" dir="l" state="m"/>
    <connection from=":J1_17" to="J1S1" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":J1_11" to="J1ME" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":J1_12" to="J1S1" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":J1_13" to="J1ME" fromLane="0" toLane="1" dir="s" state="M"/>
    <connection from=":J1_13" to="J1ME" fromLane="1" toLane="2" dir="s" state="M"/>
    <connection from=":J1_13" to="J1ME" fromLane="2" toLane="3" dir="s" state="M"/>
    <connection from=":J1_13" to="J1ME" fromLane="3" toLane="4" dir="s" state="M"/>
    <connection from=":J2_0" to="J2J1" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":J2_1" to="J2S2" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":J2_2" to="J2J3" fromLane="0" toLane="3" via=":J2_18_0" dir="l" state="m"/>
    <connection from=":J2_18" to="J2J3" fromLane="0" toLane="3" dir="l" state="M"/>
    <connection from=":J2_3" to="J2N2" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":J2_4" to="J2J1" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":J2_4" to="J2J1" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":J2_4" to="J2J1" fromLane="2" toLane="2" dir="s" state="M"/>
    <connection from=":J2_4" to="J2J1" fromLane="3" toLane="3" dir="s" state="M"/>
    <connection from=":J2_8" to="J2S2" fromLane="0" toLane="0" via=":J2_19_0" dir="l" state="m"/>
    <connection from=":J2_19" to="J2S2" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":J2_9" to="J2J3" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":J2_10" to="J2N2" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":J2_11" to="J2J1" fromLane="0" toLane="3" via=":J2_20_0" dir="l" state="m"/>
    <connection from=":J2_20" to="J2J1" fromLane="0" toLane="3" dir="l" state="M"/>
    <connection from=":J2_12" to="J2S2" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":J2_13" to="J2J3" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":J2_13" to="J2J3" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":J2_13" to="J2J3" fromLane="2" toLane="2" dir="s" state="M"/>
    <connection from=":J2_13" to="J2J3" fromLane="3" toLane="3" dir="s" state="M"/>
    <connection from=":J2_17" to="J2N2" fromLane="0" toLane="0" via=":J2_21_0" dir="l" state="m"/>
    <connection from=":J2_21" to="J2N2" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":J3_0" to="J3MW" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":J3_1" to="J3N3" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":J3_2" to="J3MW" fromLane="0" toLane="1" dir="s" state="M"/>
    <connection from=":J3_2" to="J3MW" fromLane="1" toLane="2" dir="s" state="M"/>
    <connection from=":J3_2" to="J3MW" fromLane="2" toLane="3" dir="s" state="M"/>
    <connection from=":J3_2" to="J3MW" fromLane="3" toLane="4" dir="s" state="M"/>
    <connection from=":J3_6" to="J3E" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":J3_6" to="J3E" fromLane="1" toLane="1" dir="r" state="M"/>
    <connection from=":J3_8" to="J3N3" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":J3_9" to="J3MW" fromLane="0" toLane="3" dir="l" state="M"/>
    <connection from=":J3_9" to="J3MW" fromLane="1" toLane="4" dir="l" state="M"/>
    <connection from=":J3_11" to="J3S3" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":J3_12" to="J3E" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":J3_12" to="J3E" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":J3_12" to="J3E" fromLane="2" toLane="2" dir="s" state="M"/>
    <connection from=":J3_12" to="J3E" fromLane="3" toLane="3" dir="s" state="M"/>
    <connection from=":J3_16" to="J3N3" fromLane="0" toLane="0" via=":J3_17_0" dir="l" state="m"/>
    <connection from=":J3_17" to="J3N3" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":ME_0" to="MEJ2" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":ME_0" to="MEJ2" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":ME_0" to="MEJ2" fromLane="2" toLane="2" dir="s" state="M"/>
    <connection from=":ME_0" to="MEJ2" fromLane="3" toLane="3" dir="s" state="M"/>
    <connection from=":MW_0" to="MWJ2" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":MW_0" to="MWJ2" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":MW_0" to="MWJ2" fromLane="2" toLane="2" dir="s" state="M"/>
    <connection from=":MW_0" to="MWJ2" fromLane="3" toLane="3" dir="s" state="M"/>

</net>
