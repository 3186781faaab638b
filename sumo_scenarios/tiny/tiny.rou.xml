<routes>
    <vType id="cav" length="4.0" accel="2.6" decel="4.5" sigma="0.0" tau="1.0" color="0,160,255">
        <param key="isac.role" value="CAV"/>
    </vType>
    <vType id="hdv" length="4.5" accel="2.6" decel="4.5" sigma="0.5" tau="1.0" color="255,140,0">
        <param key="isac.role" value="HDV"/>
    </vType>
    <vType id="hdv_slow" length="4.5" accel="1.5" decel="4.5" sigma="0.5" maxSpeed="6" color="255,80,0">
        <param key="isac.role" value="HDV"/>
    </vType>
    <route id="r" edges="AB"/>
    <vehicle id="v00" type="hdv_slow" route="r" depart="0.0" departLane="0" departSpeed="6"/>
    <vehicle id="v01" type="cav" route="r" depart="1.0" departLane="0" departSpeed="12"/>
    <vehicle id="v02" type="hdv" route="r" depart="2.0" departLane="1" departSpeed="12"/>
    <vehicle id="v03" type="cav" route="r" depart="3.0" departLane="1" departSpeed="12"/>
    <vehicle id="v04" type="hdv" route="r" depart="4.0" departLane="0" departSpeed="12"/>
    <vehicle id="v05" type="cav" route="r" depart="5.0" departLane="0" departSpeed="12"/>
    <vehicle id="v06" type="hdv" route="r" depart="6.0" departLane="1" departSpeed="12"/>
    <vehicle id="v07" type="cav" route="r" depart="7.0" departLane="1" departSpeed="12"/>
    <vehicle id="v08" type="hdv" route="r" depart="8.0" departLane="0" departSpeed="12"/>
    <vehicle id="v09" type="cav" route="r" depart="9.0" departLane="0" departSpeed="12"/>
    <vehicle id="v10" type="hdv" route="r" depart="10.0" departLane="1" departSpeed="12"/>
    <vehicle id="v11" type="cav" route="r" depart="11.0" departLane="1" departSpeed="12"/>
    <vehicle id="v12" type="hdv" route="r" depart="12.0" departLane="0" departSpeed="12"/>
    <vehicle id="v13" type="cav" route="r" depart="13.0" departLane="0" departSpeed="12"/>
    <vehicle id="v14" type="hdv" route="r" depart="14.0" departLane="1" departSpeed="12"/>
    <vehicle id="v15" type="cav" route="r" depart="15.0" departLane="1" departSpeed="12"/>
</routes>
