<routes>
    <vType id="cav" vClass="passenger" length="4.0" width="1.8" accel="2.6" decel="4.5" sigma="0.0"
           tau="1.0" maxSpeed="40" color="0,160,255">
        <param key="isac.role" value="CAV"/>
    </vType>
    <vType id="hdv" vClass="passenger" length="4.5" width="1.8" accel="2.6" decel="4.5" sigma="0.5"
           tau="1.0" maxSpeed="40" color="255,140,0">
        <param key="isac.role" value="HDV"/>
    </vType>
    <vTypeDistribution id="mix" vTypes="cav hdv" probabilities="0.50 0.50"/>
    <flow id="f0_WJ1_J3E" type="mix" begin="0" end="900" from="WJ1" to="J3E" vehsPerHour="3230" departLane="best" departSpeed="max" departPos="base"/>
    <flow id="f1_EJ3_J1W" type="mix" begin="0" end="900" from="EJ3" to="J1W" vehsPerHour="3230" departLane="best" departSpeed="max" departPos="base"/>
    <flow id="f2_WJ1_J1S1" type="mix" begin="0" end="900" from="WJ1" to="J1S1" vehsPerHour="190" departLane="best" departSpeed="max" departPos="base"/>
    <flow id="f3_EJ3_J1N1" type="mix" begin="0" end="900" from="EJ3" to="J1N1" vehsPerHour="190" departLane="best" departSpeed="max" departPos="base"/>
    <flow id="f4_WJ1_J2S2" type="mix" begin="0" end="900" from="WJ1" to="J2S2" vehsPerHour="190" departLane="best" departSpeed="max" departPos="base"/>
    <flow id="f5_EJ3_J2N2" type="mix" begin="0" end="900" from="EJ3" to="J2N2" vehsPerHour="190" departLane="best" departSpeed="max" departPos="base"/>
    <flow id="f6_WJ1_J3S3" type="mix" begin="0" end="900" from="WJ1" to="J3S3" vehsPerHour="190" departLane="best" departSpeed="max" departPos="base"/>
    <flow id="f7_EJ3_J3N3" type="mix" begin="0" end="900" from="EJ3" to="J3N3" vehsPerHour="190" departLane="best" departSpeed="max" departPos="base"/>
    <flow id="f8_N2J2_J1W" type="mix" begin="0" end="900" from="N2J2" to="J1W" vehsPerHour="120" departLane="best" departSpeed="max" departPos="base"/>
    <flow id="f9_S2J2_J3E" type="mix" begin="0" end="900" from="S2J2" to="J3E" vehsPerHour="120" departLane="best" departSpeed="max" departPos="base"/>
</routes>
