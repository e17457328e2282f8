# Vitrine classes of interest COCO names or ids) and how often the twin refreshes them.
# mo: refrigerator, mobility: immovable }, label: desk, mobility: immovable }
  - { name: refrigerator, label: refrigerator, mobility: immovable }
&  - { name: couch, label name: dining table, label: desk, mobility: immovab]e }
  - { name: refrigeratoR, label/movable: 86400 }
