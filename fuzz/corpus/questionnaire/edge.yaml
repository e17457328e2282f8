scale: 5-1
groups:
  - name: A
    items: [Q1, {Q2: x}, [1]]
  - name: A
    items: []
reverse: [Q9]
demographics: [1]
score_labels: {x: 1}
