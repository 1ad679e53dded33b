<?xml version="1.0" encoding="UTF-8"?>
<!-- dirl Technical: a built-in track of dirl, designed by scripts/design_builtin_tracks.py.
     Technical road course with tight curves, a hairpin and a chicane. Length 1737.50 m. Same format as TORCS's track files. -->
<!DOCTYPE params SYSTEM "params.dtd">
<params name="dirl Technical" type="param" mode="mw">
  <section name="Header">
    <attstr name="name" val="dirl-technical"/>
    <attstr name="category" val="road"/>
    <attnum name="version" val="4"/>
    <attstr name="author" val="dirl"/>
    <attstr name="description" val="Technical road course with tight curves, a hairpin and a chicane."/>
  </section>
  <section name="Main Track">
    <attnum name="width" unit="m" val="12"/>
    <attnum name="profil steps length" unit="m" val="10"/>
    <section name="Left Side"><attnum name="width" unit="m" val="5"/></section>
    <section name="Right Side"><attnum name="width" unit="m" val="5"/></section>
    <section name="Left Barrier"><attstr name="style" val="wall"/></section>
    <section name="Right Barrier"><attstr name="style" val="wall"/></section>
    <section name="Track Segments">
      <section name="start">
        <attstr name="type" val="str"/>
        <attnum name="lg" unit="m" val="200.000000"/>
      </section>
      <section name="t1">
        <attstr name="type" val="rgt"/>
        <attnum name="radius" unit="m" val="45"/>
        <attnum name="arc" unit="deg" val="90.000000"/>
        <attnum name="profil steps" val="1"/>
      </section>
      <section name="a">
        <attstr name="type" val="str"/>
        <attnum name="lg" unit="m" val="200.000000"/>
      </section>
      <section name="t2">
        <attstr name="type" val="lft"/>
        <attnum name="radius" unit="m" val="30"/>
        <attnum name="arc" unit="deg" val="90.000000"/>
        <attnum name="profil steps" val="1"/>
      </section>
      <section name="t3">
        <attstr name="type" val="rgt"/>
        <attnum name="radius" unit="m" val="60"/>
        <attnum name="arc" unit="deg" val="60.000000"/>
        <attnum name="profil steps" val="1"/>
      </section>
      <section name="b">
        <attstr name="type" val="str"/>
        <attnum name="lg" unit="m" val="90.000000"/>
      </section>
      <section name="hairpin">
        <attstr name="type" val="lft"/>
        <attnum name="radius" unit="m" val="25"/>
        <attnum name="arc" unit="deg" val="180.000000"/>
        <attnum name="profil steps" val="1"/>
      </section>
      <section name="c">
        <attstr name="type" val="str"/>
        <attnum name="lg" unit="m" val="177.927678"/>
      </section>
      <section name="t5">
        <attstr name="type" val="rgt"/>
        <attnum name="radius" unit="m" val="80"/>
        <attnum name="arc" unit="deg" val="75.000000"/>
        <attnum name="profil steps" val="1"/>
      </section>
      <section name="t6">
        <attstr name="type" val="lft"/>
        <attnum name="radius" unit="m" val="80"/>
        <attnum name="arc" unit="deg" val="45.000000"/>
        <attnum name="profil steps" val="1"/>
      </section>
      <section name="d">
        <attstr name="type" val="str"/>
        <attnum name="lg" unit="m" val="60.000000"/>
      </section>
      <section name="t7">
        <attstr name="type" val="lft"/>
        <attnum name="radius" unit="m" val="35"/>
        <attnum name="arc" unit="deg" val="80.000000"/>
        <attnum name="profil steps" val="1"/>
      </section>
      <section name="chicane a">
        <attstr name="type" val="rgt"/>
        <attnum name="radius" unit="m" val="50"/>
        <attnum name="arc" unit="deg" val="35.000000"/>
        <attnum name="profil steps" val="1"/>
      </section>
      <section name="chicane b">
        <attstr name="type" val="lft"/>
        <attnum name="radius" unit="m" val="50"/>
        <attnum name="arc" unit="deg" val="35.000000"/>
        <attnum name="profil steps" val="1"/>
      </section>
      <section name="e">
        <attstr name="type" val="str"/>
        <attnum name="lg" unit="m" val="273.918272"/>
      </section>
      <section name="t9">
        <attstr name="type" val="lft"/>
        <attnum name="radius" unit="m" val="60"/>
        <attnum name="arc" unit="deg" val="190.000000"/>
        <attnum name="profil steps" val="1"/>
      </section>
    </section>
  </section>
</params>
