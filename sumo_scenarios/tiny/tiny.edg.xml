<edges>
    <edge id="AB" from="A" to="B" numLanes="2" width="3.5" speed="13.89" spreadType="center"/>
</edges>
