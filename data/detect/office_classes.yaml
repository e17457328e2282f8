# Vitrine classes of interest (COCO names or ids) and how often the twin refreshes them.
# movable: every frame; partially_movable: every 5 minutes; immovable: every 24 hours.
# score_thresholds: per model (its description's name), fitted by `vitrine eval detect --fit-thresholds`.
classes:
  - { id: 1, name: "person", label: "person", mobility: movable }
  - { id: 62, name: "chair", label: "chair", mobility: movable }
  - { id: 76, name: "keyboard", label: "keyboard", mobility: partially_movable }
  - { id: 73, name: "laptop", label: "laptop", mobility: partially_movable }
  - { id: 72, name: "tv", label: "monitor", mobility: partially_movable }
  - { id: 74, name: "mouse", label: "mouse", mobility: partially_movable }
  - { id: 67, name: "dining table", label: "desk", mobility: immovable }
  - { id: 82, name: "refrigerator", label: "refrigerator", mobility: immovable }
  - { id: 63, name: "couch", label: "couch", mobility: immovable }
update_period_s: { movable: 0, partially_movable: 300, immovable: 86400 }
score_thresholds:
  "yolox-nano-640": { default: 0.260 }
