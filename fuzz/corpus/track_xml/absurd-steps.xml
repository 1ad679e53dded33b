<?xml version="1.0" encoding="UTF-8"?>
<params name="t" type="param" mode="mw">
<section name="Header"><attstr name="name" val="T"/><attstr name="category" val="road"/></section>
<section name="Main Track"><attnum name="width" unit="m" val="12"/>
<section name="Track Segments"><section name="a"><attstr name="type" val="str"/><attnum name="lg" val="100"/><attnum name="profil steps" val="1e9"/></section><section name="b"><attstr name="type" val="str"/><attnum name="lg" val="1e5"/><attnum name="profil steps length" val="1e-300"/></section></section></section></params>
