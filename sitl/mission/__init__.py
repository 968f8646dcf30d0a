"""The vehicle side of missions: the mission protocol server, what each store keeps, AUTO's execution."""
