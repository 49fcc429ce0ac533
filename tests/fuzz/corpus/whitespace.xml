<Rob Type="KUKA">
  <RIst X="1.5" Y="2.25" Z="3.125" A="4.0625" B="5.03125" C="6.015625" />
  <IPOC>42</IPOC>
</Rob>
