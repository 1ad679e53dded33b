<?xml version="1.0" encoding="UTF-8"?>
<!-- dirl Spirals: a built-in track of dirl, designed by scripts/design_builtin_tracks.py.
     Curves that tighten and open (spirals with end radius). Length 1350.73 m. Same format as TORCS's track files. -->
<!DOCTYPE params SYSTEM "params.dtd">
<params name="dirl Spirals" type="param" mode="mw">
  <section name="Header">
    <attstr name="name" val="dirl-spirals"/>
    <attstr name="category" val="road"/>
    <attnum name="version" val="4"/>
    <attstr name="author" val="dirl"/>
    <attstr name="description" val="Curves that tighten and open (spirals with end radius)."/>
  </section>
  <section name="Main Track">
    <attnum name="width" unit="m" val="13"/>
    <attnum name="profil steps length" unit="m" val="10"/>
    <section name="Left Side"><attnum name="width" unit="m" val="5"/></section>
    <section name="Right Side"><attnum name="width" unit="m" val="5"/></section>
    <section name="Left Barrier"><attstr name="style" val="wall"/></section>
    <section name="Right Barrier"><attstr name="style" val="wall"/></section>
    <section name="Track Segments">
      <section name="start">
        <attstr name="type" val="str"/>
        <attnum name="lg" unit="m" val="250.000000"/>
      </section>
      <section name="spiral in">
        <attstr name="type" val="lft"/>
        <attnum name="radius" unit="m" val="200"/>
        <attnum name="end radius" unit="m" val="60"/>
        <attnum name="arc" unit="deg" val="60.000000"/>
        <attnum name="profil steps" val="20"/>
      </section>
      <section name="apex">
        <attstr name="type" val="lft"/>
        <attnum name="radius" unit="m" val="60"/>
        <attnum name="arc" unit="deg" val="40.000000"/>
        <attnum name="profil steps" val="6"/>
      </section>
      <section name="spiral out">
        <attstr name="type" val="lft"/>
        <attnum name="radius" unit="m" val="60"/>
        <attnum name="end radius" unit="m" val="180"/>
        <attnum name="arc" unit="deg" val="80.000000"/>
        <attnum name="profil steps" val="20"/>
      </section>
      <section name="a">
        <attstr name="type" val="str"/>
        <attnum name="lg" unit="m" val="192.939105"/>
      </section>
      <section name="s-bend a">
        <attstr name="type" val="rgt"/>
        <attnum name="radius" unit="m" val="120"/>
        <attnum name="end radius" unit="m" val="60"/>
        <attnum name="arc" unit="deg" val="45.000000"/>
        <attnum name="profil steps" val="10"/>
      </section>
      <section name="s-bend b">
        <attstr name="type" val="lft"/>
        <attnum name="radius" unit="m" val="60"/>
        <attnum name="end radius" unit="m" val="120"/>
        <attnum name="arc" unit="deg" val="45.000000"/>
        <attnum name="profil steps" val="10"/>
      </section>
      <section name="b">
        <attstr name="type" val="str"/>
        <attnum name="lg" unit="m" val="60.000000"/>
      </section>
      <section name="s3">
        <attstr name="type" val="lft"/>
        <attnum name="radius" unit="m" val="80"/>
        <attnum name="end radius" unit="m" val="50"/>
        <attnum name="arc" unit="deg" val="90.000000"/>
        <attnum name="profil steps" val="16"/>
      </section>
      <section name="c">
        <attstr name="type" val="str"/>
        <attnum name="lg" unit="m" val="56.555014"/>
      </section>
      <section name="s4">
        <attstr name="type" val="lft"/>
        <attnum name="radius" unit="m" val="50"/>
        <attnum name="end radius" unit="m" val="140"/>
        <attnum name="arc" unit="deg" val="60.000000"/>
        <attnum name="profil steps" val="16"/>
      </section>
      <section name="tail">
        <attstr name="type" val="lft"/>
        <attnum name="radius" unit="m" val="140"/>
        <attnum name="arc" unit="deg" val="30.000000"/>
        <attnum name="profil steps" val="6"/>
      </section>
      <section name="finish">
        <attstr name="type" val="str"/>
        <attnum name="lg" unit="m" val="80.000000"/>
      </section>
    </section>
  </section>
</params>
