<additional>
    <poi id="rsu_0" type="rsu" x="75" y="8" color="255,0,0">
        <param key="isac.axis_deg" value="0"/>
        <param key="isac.height_m" value="15"/>
    </poi>
    <poi id="rsu_1" type="rsu" x="225" y="-8" color="255,0,0">
        <param key="isac.axis_deg" value="0"/>
        <param key="isac.height_m" value="15"/>
    </poi>
</additional>
