<?xml version="1.0" encoding="UTF-8"?>
<params xmlns:xi="http://www.w3.org/2001/XInclude" name="t" type="param" mode="mw">
<xi:include href="/etc/passwd" parse="text"/><section name="Header"><attstr name="name" val="T"/><attstr name="category" val="road"/></section>
<section name="Main Track"><attnum name="width" unit="m" val="12"/>
<section name="Track Segments"><section name="a"><attstr name="type" val="str"/><attnum name="lg" val="100"/></section></section></section></params>
