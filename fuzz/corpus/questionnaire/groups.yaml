# Structure of the demo visitor questionnaire (seed A's virtual-museum MOS study):
# 11 items answered on a 1-5 scale, in three groups. Used by
#   vitrine survey analyze data/survey/responses.csv --groups data/survey/groups.yaml
# Each item is "column: question"; the column must exist in the responses CSV.
title: Virtual museum visitor study (MOS, 1-5)
scale: 1-5
score_labels: {1: Bad, 2: Poor, 3: Fair, 4: Good, 5: Excellent}
# Demographic columns of the CSV (all optional; omit a key if the column does not exist).
demographics: {id: respondent, age: age, sex: sex, stage: stage}
groups:
  - name: Content presentation
    items:
      - Q1: The exhibits are presented clearly
      - Q2: The 3D models look like the real objects
      - Q3: The introductions to the exhibits are informative
      - Q4: Pictures, audio and video enrich the exhibits
  - name: Function design
    items:
      - Q5: Moving through the halls is easy
      - Q6: Rotating and zooming the exhibits works well
      - Q7: The guide helps me find the exhibits I look for
      - Q8: Scenes and models load quickly
  - name: Usage feeling
    items:
      - Q9: The virtual visit is enjoyable
      - Q10: I would recommend the virtual museum to others
      - Q11: The visit makes me want to see the real museum
# Negatively worded items (recoded as min+max-answer for reliability): none here.
# reverse: [Q8]
