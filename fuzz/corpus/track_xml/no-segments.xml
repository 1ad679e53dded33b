<?xml version="1.0" encoding="UTF-8"?>
<params name="t" type="param" mode="mw">
<section name="Header"><attstr name="name" val="T"/><attstr name="category" val="road"/></section>
<section name="Main Track"><attnum name="width" unit="m" val="12"/>
<section name="Track Segments"></section></section></params>
