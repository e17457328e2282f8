<?xml version="1.0" encoding="utf-8"?>
<annotations>
  <version>1.1</version>
  <meta><task><labels><label><name>person</name></label><label><name>chair</name></label></labels></task></meta>
  <image id="0" name="a.jpg" width="640" height="480">
    <box label="person" xtl="10" ytl="20" xbr="40.5" ybr="60" occluded="0"/>
    <polygon label="chair" points="1,2;3,4;5,6"/>
  </image>
  <image id="1" name="b.jpg" width="320" height="240"/>
</annotations>
