<?xml version="1.0" encoding="UTF-8"?>
<params name="t" type="param" mode="mw">
<section name="Header"><attstr name="name" val="T"/><attstr name="category" val="road"/></section>
<section name="Main Track"><attnum name="width" unit="m" val="12"/>
<section name="Track Segments"><section name="a"><attstr name="type" val="str"/><attnum name="lg" val="NaN"/></section><section name="b"><attstr name="type" val="str"/><attnum name="lg" val="inf"/></section><section name="c"><attstr name="type" val="str"/><attnum name="lg" val="1e400"/></section><section name="d"><attstr name="type" val="rgt"/><attnum name="radius" val="-5"/><attnum name="arc" unit="deg" val="90"/></section><section name="e"><attstr name="type" val="str"/><attnum name="lg" val="0x10"/></section><section name="f"><attstr name="type" val="str"/><attnum name="lg" val="1e308"/><attnum name="z start" unit="km" val="1e308"/></section></section></section></params>
