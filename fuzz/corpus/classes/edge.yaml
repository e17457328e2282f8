classes: [ {id: 1e10, mobility: 3}, 5, {name: [x]} ]
update_period_s: [1]
