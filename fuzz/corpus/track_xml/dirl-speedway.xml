<?xml version="1.0" encoding="UTF-8"?>
<!-- dirl Speedway: a built-in track of dirl, designed by scripts/design_builtin_tracks.py.
     Fast flowing circuit with long straights and wide banked curves (default). Length 2187.71 m. Same format as TORCS's track files. -->
<!DOCTYPE params SYSTEM "params.dtd">
<params name="dirl Speedway" type="param" mode="mw">
  <section name="Header">
    <attstr name="name" val="dirl-speedway"/>
    <attstr name="category" val="road"/>
    <attnum name="version" val="4"/>
    <attstr name="author" val="dirl"/>
    <attstr name="description" val="Fast flowing circuit with long straights and wide banked curves (default)."/>
  </section>
  <section name="Main Track">
    <attnum name="width" unit="m" val="15"/>
    <attnum name="profil steps length" unit="m" val="10"/>
    <section name="Left Side"><attnum name="width" unit="m" val="6"/></section>
    <section name="Right Side"><attnum name="width" unit="m" val="6"/></section>
    <section name="Left Barrier"><attstr name="style" val="wall"/></section>
    <section name="Right Barrier"><attstr name="style" val="wall"/></section>
    <section name="Track Segments">
      <section name="start straight">
        <attstr name="type" val="str"/>
        <attnum name="lg" unit="m" val="300.000000"/>
        <attnum name="z end" unit="m" val="0"/>
      </section>
      <section name="turn 1">
        <attstr name="type" val="lft"/>
        <attnum name="radius" unit="m" val="100"/>
        <attnum name="arc" unit="deg" val="45.000000"/>
        <attnum name="profil steps" val="1"/>
        <attnum name="banking end" unit="deg" val="-4"/>
      </section>
      <section name="turn 1b">
        <attstr name="type" val="lft"/>
        <attnum name="radius" unit="m" val="90"/>
        <attnum name="arc" unit="deg" val="45.000000"/>
        <attnum name="profil steps" val="1"/>
        <attnum name="z end" unit="m" val="1.5"/>
        <attnum name="banking end" unit="deg" val="-6"/>
      </section>
      <section name="back chute">
        <attstr name="type" val="str"/>
        <attnum name="lg" unit="m" val="113.445511"/>
      </section>
      <section name="turn 2">
        <attstr name="type" val="lft"/>
        <attnum name="radius" unit="m" val="90"/>
        <attnum name="arc" unit="deg" val="45.000000"/>
        <attnum name="profil steps" val="1"/>
        <attnum name="banking end" unit="deg" val="-3"/>
      </section>
      <section name="kink">
        <attstr name="type" val="rgt"/>
        <attnum name="radius" unit="m" val="400"/>
        <attnum name="arc" unit="deg" val="20.000000"/>
        <attnum name="profil steps" val="1"/>
        <attnum name="banking end" unit="deg" val="0"/>
      </section>
      <section name="turn 2b">
        <attstr name="type" val="lft"/>
        <attnum name="radius" unit="m" val="80"/>
        <attnum name="arc" unit="deg" val="65.000000"/>
        <attnum name="profil steps" val="1"/>
        <attnum name="z end" unit="m" val="2"/>
      </section>
      <section name="back straight">
        <attstr name="type" val="str"/>
        <attnum name="lg" unit="m" val="498.525653"/>
      </section>
      <section name="turn 3">
        <attstr name="type" val="lft"/>
        <attnum name="radius" unit="m" val="150"/>
        <attnum name="arc" unit="deg" val="90.000000"/>
        <attnum name="profil steps" val="1"/>
        <attnum name="z end" unit="m" val="1"/>
        <attnum name="banking end" unit="deg" val="-6"/>
      </section>
      <section name="turn 4">
        <attstr name="type" val="lft"/>
        <attnum name="radius" unit="m" val="280"/>
        <attnum name="arc" unit="deg" val="90.000000"/>
        <attnum name="profil steps" val="1"/>
        <attnum name="banking end" unit="deg" val="-2"/>
      </section>
      <section name="run to line">
        <attstr name="type" val="str"/>
        <attnum name="lg" unit="m" val="150.000000"/>
        <attnum name="z end" unit="m" val="0"/>
        <attnum name="banking end" unit="deg" val="0"/>
      </section>
    </section>
  </section>
</params>
