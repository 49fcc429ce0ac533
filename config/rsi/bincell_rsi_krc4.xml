<!--
  bincell: RSI 3.x ethernet configuration for KR C4 / KR C5 (copy to C:\KRC\ROBOTER\Config\User\Common\SensorInterface\).
  The robot sends <Rob> every 4 ms (#IPO_FAST) to the cell PC and expects <Sen> with the same IPOC.
  Match in config/cell.yaml:  rsi.sentype = ImFree, rsi.correction_tag = RKorr, rsi.digout_tag = DiO,
  rsi.digin_tag = DiL, rsi.send_stop = true, rsi.listen_port = PORT below.
-->
<ROOT>
  <CONFIG>
    <IP_NUMBER>192.168.10.10</IP_NUMBER>   <!-- the cell PC (rsi.listen_address) -->
    <PORT>49152</PORT>                     <!-- rsi.listen_port -->
    <SENTYPE>ImFree</SENTYPE>              <!-- rsi.sentype: the Type attribute of <Sen> -->
    <ONLYSEND>FALSE</ONLYSEND>
  </CONFIG>
  <!-- Robot to PC: read by name, any order. -->
  <SEND>
    <ELEMENTS>
      <ELEMENT TAG="DEF_RIst" TYPE="DOUBLE" INDX="INTERNAL" />   <!-- actual flange pose, base frame -->
      <ELEMENT TAG="DEF_RSol" TYPE="DOUBLE" INDX="INTERNAL" />
      <ELEMENT TAG="DEF_AIPos" TYPE="DOUBLE" INDX="INTERNAL" />
      <ELEMENT TAG="DEF_ASPos" TYPE="DOUBLE" INDX="INTERNAL" />
      <ELEMENT TAG="DEF_Delay" TYPE="LONG" INDX="INTERNAL" />    <!-- consecutive late answers -->
      <ELEMENT TAG="DiL" TYPE="LONG" INDX="1" />                 <!-- vacuum sensor on bit 0 (rsi.digin_bit) -->
    </ELEMENTS>
  </SEND>
  <!-- PC to robot. HOLDON="1" on motion: a late answer keeps the last correction instead of
       resetting it to zero (which, in absolute mode, would jump back to the start pose). -->
  <RECEIVE>
    <ELEMENTS>
      <ELEMENT TAG="RKorr.X" TYPE="DOUBLE" INDX="1" HOLDON="1" />
      <ELEMENT TAG="RKorr.Y" TYPE="DOUBLE" INDX="2" HOLDON="1" />
      <ELEMENT TAG="RKorr.Z" TYPE="DOUBLE" INDX="3" HOLDON="1" />
      <ELEMENT TAG="RKorr.A" TYPE="DOUBLE" INDX="4" HOLDON="1" />
      <ELEMENT TAG="RKorr.B" TYPE="DOUBLE" INDX="5" HOLDON="1" />
      <ELEMENT TAG="RKorr.C" TYPE="DOUBLE" INDX="6" HOLDON="1" />
      <ELEMENT TAG="DiO" TYPE="LONG" INDX="7" HOLDON="1" />      <!-- vacuum valve -->
      <ELEMENT TAG="Stop" TYPE="BOOL" INDX="8" HOLDON="0" />     <!-- 1 ends the RSI motion command -->
    </ELEMENTS>
  </RECEIVE>
</ROOT>
