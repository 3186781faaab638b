<additional>
    <poi id="rsu_0" type="rsu" x="125.0" y="20.0" color="255,0,0">
        <param key="isac.axis_deg" value="0"/>
        <param key="isac.height_m" value="15"/>
    </poi>
    <poi id="rsu_1" type="rsu" x="375.0" y="-20.0" color="255,0,0">
        <param key="isac.axis_deg" value="0"/>
        <param key="isac.height_m" value="15"/>
    </poi>
    <poi id="rsu_2" type="rsu" x="625.0" y="20.0" color="255,0,0">
        <param key="isac.axis_deg" value="0"/>
        <param key="isac.height_m" value="15"/>
    </poi>
    <poi id="rsu_3" type="rsu" x="875.0" y="-20.0" color="255,0,0">
        <param key="isac.axis_deg" value="0"/>
        <param key="isac.height_m" value="15"/>
    </poi>
</additional>
