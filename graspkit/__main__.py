from graspkit._entry import main

main()
