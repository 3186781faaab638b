<routes>
    <vType id="cav" vClass="passenger" length="4.0" width="1.8" accel="2.6" decel="4.5" sigma="0.0"
           tau="1.0" maxSpeed="1" color="0,160,255">
        <param key="isac.role" value="CAV"/>
    </vType>
    <vType id="hdv" vClass="passenger" length="4.5" width="1.8" accel="2.6" decel="4.5" sigma="0.5"
           tau="1.0" maxSpeed="1" color="255,140,0">
        <param key="isac.role" value="HDV"/>
    </vType>
    <vTypeDistribution id="mix" vTypes="cav hdv" probabilities="0.50 0.50"/>
    <flow id="f0_WJ1_J3E" type="mix" begin="0" end="900" from="WJ1" to="J3E" vehsPerHour="4000" departLane="random" departSpeed="max" departPos="random_free"/>
    <flow id="f1_J1J2_J3E" type="mix" begin="0" end="900" from="J1J2" to="J3E" vehsPerHour="4000" departLane="random" departSpeed="max" departPos="random_free"/>
    <flow id="f2_J2J3_J3E" type="mix" begin="0" end="900" from="J2J3" to="J3E" vehsPerHour="4000" departLane="random" departSpeed="max" departPos="random_free"/>
    <flow id="f3_J3E_J3E" type="mix" begin="0" end="900" from="J3E" to="J3E" vehsPerHour="4000" departLane="random" departSpeed="max" departPos="random_free"/>
    <flow id="f4_EJ3_J1W" type="mix" begin="0" end="900" from="EJ3" to="J1W" vehsPerHour="4000" departLane="random" departSpeed="max" departPos="random_free"/>
    <flow id="f5_J3J2_J1W" type="mix" begin="0" end="900" from="J3J2" to="J1W" vehsPerHour="4000" departLane="random" departSpeed="max" departPos="random_free"/>
    <flow id="f6_J2J1_J1W" type="mix" begin="0" end="900" from="J2J1" to="J1W" vehsPerHour="4000" departLane="random" departSpeed="max" departPos="random_free"/>
    <flow id="f7_J1W_J1W" type="mix" begin="0" end="900" from="J1W" to="J1W" vehsPerHour="4000" departLane="random" departSpeed="max" departPos="random_free"/>
</routes>
