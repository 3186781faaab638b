<routes>
    <vType id="cav" vClass="passenger" length="4.5" width="1.8" accel="2.6" decel="4.5" sigma="0.0" tau="1.0" maxSpeed="40" color="0,160,255">
        <param key="isac.role" value="CAV"/>
    </vType>
    <vType id="hdv" vClass="passenger" length="4.5" width="1.8" accel="2.6" decel="4.5" sigma="0.5" tau="1.0" speedFactor="normc(1.0,0.12,0.8,1.3)" maxSpeed="40" laneChangeModel="SL2015" lcAssertive="2.0" lcCooperative="0.3" lcSpeedGain="2.0" lcImpatience="0.5" lcKeepRight="0.5" maxSpeedLat="1.2" color="255,140,0">
        <param key="isac.role" value="HDV"/>
    </vType>
    <vType id="truck" vClass="truck" length="12.0" width="2.5" accel="1.3" decel="4.0" sigma="0.5" tau="1.5" speedFactor="normc(0.9,0.05,0.8,1.0)" maxSpeed="40" laneChangeModel="SL2015" lcAssertive="2.0" lcCooperative="0.3" lcSpeedGain="2.0" lcImpatience="0.5" lcKeepRight="0.5" maxSpeedLat="1.2" color="120,120,120">
        <param key="isac.role" value="HDV"/>
    </vType>
    <vType id="artbus" vClass="bus" length="18.0" width="2.55" accel="1.2" decel="4.0" sigma="0.5" tau="1.5" speedFactor="normc(0.9,0.05,0.8,1.0)" maxSpeed="40" laneChangeModel="SL2015" lcAssertive="2.0" lcCooperative="0.3" lcSpeedGain="2.0" lcImpatience="0.5" lcKeepRight="0.5" maxSpeedLat="1.2" color="200,60,60">
        <param key="isac.role" value="HDV"/>
    </vType>
    <vType id="bus" vClass="bus" length="12.0" width="2.55" accel="1.2" decel="4.0" sigma="0.3" tau="1.5" maxSpeed="40" laneChangeModel="SL2015" lcAssertive="2.0" lcCooperative="0.3" lcSpeedGain="2.0" lcImpatience="0.5" lcKeepRight="0.5" maxSpeedLat="1.2" color="255,220,0">
        <param key="isac.role" value="HDV"/>
    </vType>
    <vTypeDistribution id="hdv_mix" vTypes="hdv truck artbus" probabilities="0.90 0.060 0.040"/>
    <flow id="f0_cav_WJ1_l1" type="cav" begin="0" end="900" from="WJ1" to="J3E" vehsPerHour="490" departLane="1" departSpeed="max" departPos="base"/>
    <flow id="f1_cav_WJ1_l2" type="cav" begin="0" end="900" from="WJ1" to="J3E" vehsPerHour="490" departLane="2" departSpeed="max" departPos="base"/>
    <flow id="f2_cav_WJ1_l3" type="cav" begin="0" end="900" from="WJ1" to="J3E" vehsPerHour="490" departLane="3" departSpeed="max" departPos="base"/>
    <flow id="f3_hdv_WJ1" type="hdv_mix" begin="0" end="900" from="WJ1" to="J3E" vehsPerHour="630" departLane="random" departSpeed="max" departPos="base"/>
    <flow id="f4_turn_J1S1" type="hdv_mix" begin="0" end="900" from="WJ1" to="J1S1" vehsPerHour="105" departLane="0" departSpeed="max" departPos="base"/>
    <flow id="f5_turn_J2S2" type="hdv_mix" begin="0" end="900" from="WJ1" to="J2S2" vehsPerHour="105" departLane="0" departSpeed="max" departPos="base"/>
    <flow id="f6_turn_J3S3" type="hdv_mix" begin="0" end="900" from="WJ1" to="J3S3" vehsPerHour="105" departLane="0" departSpeed="max" departPos="base"/>
    <flow id="f7_ramp_S1J1" type="hdv_mix" begin="0" end="900" from="S1J1" to="J3E" vehsPerHour="200" departLane="0" departSpeed="max" departPos="base"/>
    <flow id="f8_side_S2J2" type="hdv_mix" begin="0" end="900" from="S2J2" to="J3E" vehsPerHour="90" departLane="0" departSpeed="max" departPos="base"/>
    <flow id="f9_cav_EJ3_l1" type="cav" begin="0" end="900" from="EJ3" to="J1W" vehsPerHour="490" departLane="1" departSpeed="max" departPos="base"/>
    <flow id="f10_cav_EJ3_l2" type="cav" begin="0" end="900" from="EJ3" to="J1W" vehsPerHour="490" departLane="2" departSpeed="max" departPos="base"/>
    <flow id="f11_cav_EJ3_l3" type="cav" begin="0" end="900" from="EJ3" to="J1W" vehsPerHour="490" departLane="3" departSpeed="max" departPos="base"/>
    <flow id="f12_hdv_EJ3" type="hdv_mix" begin="0" end="900" from="EJ3" to="J1W" vehsPerHour="630" departLane="random" departSpeed="max" departPos="base"/>
    <flow id="f13_turn_J3N3" type="hdv_mix" begin="0" end="900" from="EJ3" to="J3N3" vehsPerHour="105" departLane="0" departSpeed="max" departPos="base"/>
    <flow id="f14_turn_J2N2" type="hdv_mix" begin="0" end="900" from="EJ3" to="J2N2" vehsPerHour="105" departLane="0" departSpeed="max" departPos="base"/>
    <flow id="f15_turn_J1N1" type="hdv_mix" begin="0" end="900" from="EJ3" to="J1N1" vehsPerHour="105" departLane="0" departSpeed="max" departPos="base"/>
    <flow id="f16_ramp_N3J3" type="hdv_mix" begin="0" end="900" from="N3J3" to="J1W" vehsPerHour="200" departLane="0" departSpeed="max" departPos="base"/>
    <flow id="f17_side_N2J2" type="hdv_mix" begin="0" end="900" from="N2J2" to="J1W" vehsPerHour="90" departLane="0" departSpeed="max" departPos="base"/>
    <flow id="bus_stop_east" type="bus" begin="0" end="900" from="WJ1" to="J3E" period="90" departLane="0" departSpeed="max">
        <stop busStop="stop_east" duration="20"/>
    </flow>
    <flow id="bus_stop_west" type="bus" begin="0" end="900" from="EJ3" to="J1W" period="90" departLane="0" departSpeed="max">
        <stop busStop="stop_west" duration="20"/>
    </flow>
</routes>
