<annotation>
  <size><width>64</width><height>48</height><depth>3</depth></size>
  <object>
    <name>box</name>
    <bndbox><xmin>8</xmin><ymin>8</ymin><xmax>56</xmax><ymax>40</ymax>
    <index>1</index>
  </object>
</annotation>
