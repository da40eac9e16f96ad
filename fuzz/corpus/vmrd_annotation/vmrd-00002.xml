<?xml version="1.0" encoding="utf-8"?>
<annotation>
  <filename>00002.jpg</filename>
  <size><width>64</width><height>48</height><depth>3</depth></size>
  <object>
    <name>cup</name>
    <bndbox><xmin>10</xmin><ymin>10</ymin><xmax>40</xmax><ymax>40</ymax></bndbox>
    <index>1</index>
    <father/>
    <children><num>2</num></children>
  </object>
  <object>
    <name> Mobile Phone </name>
    <bndbox><xmin>30</xmin><ymin>5</ymin><xmax>60</xmax><ymax>20</ymax></bndbox>
    <index>2</index>
    <father><num>1</num></father>
    <children/>
  </object>
</annotation>
