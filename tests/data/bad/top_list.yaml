# defect: a list, not a mapping
- version: 1
- drones: 3
