<!--
  bincell: RSI 2.x ethernet configuration for KR C2 (12 ms, #IPO). The KR C2 wraps data in
  <Dat TaskType="b"> and (RSI <= 2.3) sends a first packet with only an IPOC: bincell answers it.
  Match in config/cell.yaml: rsi.cycle_ms = 12, rsi.sentype = ImFree, rsi.correction_tag = RKorr.
-->
<ROOT>
  <CONFIG>
    <IP_NUMBER>192.168.10.10</IP_NUMBER>
    <PORT>49152</PORT>
    <PROTOCOL>UDP</PROTOCOL>
    <SENTYPE>ImFree</SENTYPE>
    <PROTOCOLLENGTH>Off</PROTOCOLLENGTH>
    <ONLYSEND>FALSE</ONLYSEND>
  </CONFIG>
  <SEND>
    <ELEMENTS>
      <ELEMENT TAG="DEF_RIst" TYPE="DOUBLE" INDX="INTERNAL" UNIT="0" />
      <ELEMENT TAG="DEF_RSol" TYPE="DOUBLE" INDX="INTERNAL" UNIT="0" />
      <ELEMENT TAG="DEF_Delay" TYPE="LONG" INDX="INTERNAL" UNIT="0" />
      <ELEMENT TAG="DiL" TYPE="LONG" INDX="1" UNIT="0" />
    </ELEMENTS>
  </SEND>
  <RECEIVE>
    <ELEMENTS>
      <ELEMENT TAG="RKorr.X" TYPE="DOUBLE" INDX="1" HOLDON="1" />
      <ELEMENT TAG="RKorr.Y" TYPE="DOUBLE" INDX="2" HOLDON="1" />
      <ELEMENT TAG="RKorr.Z" TYPE="DOUBLE" INDX="3" HOLDON="1" />
      <ELEMENT TAG="RKorr.A" TYPE="DOUBLE" INDX="4" HOLDON="1" />
      <ELEMENT TAG="RKorr.B" TYPE="DOUBLE" INDX="5" HOLDON="1" />
      <ELEMENT TAG="RKorr.C" TYPE="DOUBLE" INDX="6" HOLDON="1" />
      <ELEMENT TAG="DiO" TYPE="LONG" INDX="7" HOLDON="1" />
      <ELEMENT TAG="Stop" TYPE="BOOL" INDX="8" HOLDON="0" />
    </ELEMENTS>
  </RECEIVE>
</ROOT>
