<!-- An example of the paper authors' XML hand-model format, written for retarget (not one of
     their files): a 4-joint two-finger gripper, values in degrees (import it with the
     degrees option: retarget import-xml FILE, adding the flag named degrees).
     Rows of A: joint dK's weight on each dimension; a joint may weigh on several (j0 here);
     Origin, Joint_Maxima, Joint_Minima: one value per joint; Joint_Names optional. -->
<hand Name="example gripper" Dimensions="4">
  <Spread_Dimension><DimVals d0="1"/></Spread_Dimension>
  <Size_Dimension><DimVals d0="0.3" d1="-1" d3="-1"/></Size_Dimension>
  <Curl_Dimension><DimVals d2="1"/></Curl_Dimension>
  <Origin><DimVals d0="0" d1="10" d2="5" d3="10"/></Origin>
  <Joint_Maxima><DimVals d0="45" d1="90" d2="80" d3="90"/></Joint_Maxima>
  <Joint_Minima><DimVals d0="-45" d1="-10" d2="0" d3="-10"/></Joint_Minima>
  <Joint_Names><DimVals d0="rotate" d1="left_base" d2="left_tip" d3="right_base"/></Joint_Names>
</hand>
