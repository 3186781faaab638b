<additional>
    <busStop id="stop_east" lane="J2J3_0" startPos="85" endPos="115" friendlyPos="true"/>
    <busStop id="stop_west" lane="J2J1_0" startPos="85" endPos="115" friendlyPos="true"/>
</additional>
