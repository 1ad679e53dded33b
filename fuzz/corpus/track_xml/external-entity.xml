<?xml version="1.0" encoding="UTF-8"?><!DOCTYPE params SYSTEM "params.dtd" [<!ENTITY ext SYSTEM "/etc/passwd"><!ENTITY url SYSTEM "http://example.com/x.xml">]>
<params name="t" type="param" mode="mw">
<section name="Surfaces">&ext;&url;</section><section name="Header"><attstr name="name" val="T"/><attstr name="category" val="road"/></section>
<section name="Main Track"><attnum name="width" unit="m" val="12"/>
<section name="Track Segments"><section name="a"><attstr name="type" val="str"/><attnum name="lg" val="100"/></section></section></section></params>
