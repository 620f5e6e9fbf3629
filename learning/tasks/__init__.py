"""The tasks: reaching a target on the table (Gymnasium env), its observation layout and success
criterion, and the grasp-and-lift routine."""
