# Vitrine classes of interest (COCO names or ids) and how often the twin refreshes them.
# movable: every frame; partially_movable: every 5 minutes; immovable: every 24 hours.
classes:
  - { name: person, label: person, mobility: movable }
  - { name: chair, label: chair, mobility: movable }
  - { name: keyboard, label: keyboard, mobility: partially_movable }
  - { name: laptop, label: laptop, mobility: partially_movable }
  - { name: tv, label: monitor, mobility: partially_movable }
  - { name: mouse, label: mouse, mobility: partially_movable }
  - { name: dining table, label: desk, mobility: immovable }
  - { name: refrigerator, label: refrigerator, mobility: immovable }
  - { name: couch, label: couch, mobility: immovable }
update_period_s: { movable: 0, partially_movable: 300, immovable: 86400 }
