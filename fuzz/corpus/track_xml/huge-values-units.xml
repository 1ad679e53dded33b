<?xml version="1.0" encoding="UTF-8"?>
<params name="t" type="param" mode="mw">
<section name="Header"><attstr name="name" val="T"/><attstr name="category" val="road"/></section>
<section name="Main Track"><attnum name="width" unit="m" val="199.9"/>
<section name="Track Segments"><section name="a"><attstr name="type" val="str"/><attnum name="lg" val="100"/><attnum name="z start left" unit="km" val="1e306"/><attnum name="grade" val="1e300"/><attnum name="profil end tangent" unit="km" val="1e307"/></section><section name="b"><attstr name="type" val="lft"/><attnum name="radius" val="10"/><attnum name="arc" unit="deg" val="90"/><attnum name="end radius" unit="mm" val="1"/></section></section></section></params>
