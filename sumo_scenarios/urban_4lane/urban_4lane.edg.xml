<edges>
    <edge id="N1J1" from="N1" to="J1" numLanes="1" width="3.5" speed="13.89" priority="1" />
    <edge id="J1N1" from="J1" to="N1" numLanes="1" width="3.5" speed="13.89" priority="1" />
    <edge id="S1J1" from="S1" to="J1" numLanes="1" width="3.5" speed="13.89" priority="1" />
    <edge id="J1S1" from="J1" to="S1" numLanes="1" width="3.5" speed="13.89" priority="1" />
    <edge id="N2J2" from="N2" to="J2" numLanes="1" width="3.5" speed="13.89" priority="1" />
    <edge id="J2N2" from="J2" to="N2" numLanes="1" width="3.5" speed="13.89" priority="1" />
    <edge id="S2J2" from="S2" to="J2" numLanes="1" width="3.5" speed="13.89" priority="1" />
    <edge id="J2S2" from="J2" to="S2" numLanes="1" width="3.5" speed="13.89" priority="1" />
    <edge id="N3J3" from="N3" to="J3" numLanes="1" width="3.5" speed="13.89" priority="1" />
    <edge id="J3N3" from="J3" to="N3" numLanes="1" width="3.5" speed="13.89" priority="1" />
    <edge id="S3J3" from="S3" to="J3" numLanes="1" width="3.5" speed="13.89" priority="1" />
    <edge id="J3S3" from="J3" to="S3" numLanes="1" width="3.5" speed="13.89" priority="1" />
    <edge id="WJ1" from="W" to="J1" numLanes="4" width="4.0" speed="13.89" priority="3" />
    <edge id="J1ME" from="J1" to="ME" numLanes="5" width="4.0" speed="13.89" priority="3" />
    <edge id="MEJ2" from="ME" to="J2" numLanes="4" width="4.0" speed="13.89" priority="3" />
    <edge id="J2J3" from="J2" to="J3" numLanes="4" width="4.0" speed="13.89" priority="3" />
    <edge id="J3E" from="J3" to="E" numLanes="4" width="4.0" speed="13.89" priority="3" />
    <edge id="EJ3" from="E" to="J3" numLanes="4" width="4.0" speed="13.89" priority="3" />
    <edge id="J3MW" from="J3" to="MW" numLanes="5" width="4.0" speed="13.89" priority="3" />
    <edge id="MWJ2" from="MW" to="J2" numLanes="4" width="4.0" speed="13.89" priority="3" />
    <edge id="J2J1" from="J2" to="J1" numLanes="4" width="4.0" speed="13.89" priority="3" />
    <edge id="J1W" from="J1" to="W" numLanes="4" width="4.0" speed="13.89" priority="3" />
</edges>
